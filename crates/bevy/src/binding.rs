//! Morph targets matched to ARKit blendshapes by name.

use bevy_asset::Assets;
use bevy_ecs::prelude::*;
use bevy_mesh::Mesh;
use bevy_mesh::morph::MorphWeights;
use facetalk::export::retarget::Retarget;

/// The morph target names of an entity's [`MorphWeights`], in weight order, for entities whose
/// names the plugin cannot read from the mesh (no `first_mesh` handle, a mesh without names, a
/// headless world without meshes, or a mesh loaded for the render world only, whose names are
/// gone from the main world once extracted). When present it wins over the mesh's names.
#[derive(Component, Clone, Debug, Default, PartialEq, Eq)]
pub struct MorphTargetNames(pub Vec<String>);

/// How an entity's morph targets map onto ARKit: added (and kept up to date) by the plugin on
/// every entity with [`MorphWeights`] whose target names are known.
#[derive(Component, Clone, Debug, PartialEq, Eq)]
pub struct ArkitBinding {
    names: Vec<String>,
    retarget: Retarget,
}

impl ArkitBinding {
    /// Matches `target_names` (in weight order) to ARKit names.
    pub fn new(target_names: Vec<String>) -> Self {
        let retarget = Retarget::new(&target_names);
        Self {
            names: target_names,
            retarget,
        }
    }

    /// The target names, in weight order.
    pub fn target_names(&self) -> &[String] {
        &self.names
    }

    /// For each target, the index in [`ARKIT_NAMES`](crate::ARKIT_NAMES) of the blendshape that
    /// drives it (`None`: the plugin leaves it alone).
    pub fn arkit_indices(&self) -> &[Option<usize>] {
        &self.retarget.source
    }

    /// The targets no ARKit blendshape drives.
    pub fn unmatched_targets(&self) -> &[String] {
        &self.retarget.unmatched_targets
    }

    /// The ARKit blendshapes that drive no target.
    pub fn missing_arkit(&self) -> &[&'static str] {
        &self.retarget.missing_arkit
    }

    /// Writes the weights of matched targets from `arkit` (canonical ARKit order); targets past
    /// the names, unmatched ones and ARKit weights `arkit` lacks are left as they are.
    pub(crate) fn write(&self, arkit: &[f32], weights: &mut [f32]) {
        for (weight, source) in weights.iter_mut().zip(&self.retarget.source) {
            if let Some(value) = source.and_then(|i| arkit.get(i)) {
                *weight = *value;
            }
        }
    }
}

/// Adds or refreshes [`ArkitBinding`] where the target names are known and differ from the
/// binding's.
pub(crate) fn bind_targets(
    mut commands: Commands,
    meshes: Option<Res<Assets<Mesh>>>,
    query: Query<(
        Entity,
        &MorphWeights,
        Option<&MorphTargetNames>,
        Option<&ArkitBinding>,
    )>,
) {
    for (entity, weights, explicit, binding) in &query {
        let names: Option<&[String]> = match explicit {
            Some(names) => Some(&names.0),
            None => weights
                .first_mesh()
                .zip(meshes.as_deref())
                .and_then(|(handle, meshes)| meshes.get(handle))
                .and_then(|mesh| mesh.try_morph_target_names().ok().flatten()),
        };
        let Some(names) = names else {
            continue;
        };
        if binding.is_none_or(|b| b.names != names) {
            commands
                .entity(entity)
                .insert(ArkitBinding::new(names.to_vec()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_arkit_in_any_spelling_and_others_are_left_alone() {
        let binding =
            ArkitBinding::new(vec!["JawOpen".into(), "custom".into(), "eyeBlink_L".into()]);
        assert_eq!(binding.arkit_indices()[1], None);
        assert_eq!(binding.unmatched_targets(), ["custom".to_string()]);
        let mut arkit = vec![0.0; 52];
        let jaw = facetalk_core::arkit::index_of("jawOpen").unwrap();
        let blink = facetalk_core::arkit::index_of("eyeBlinkLeft").unwrap();
        arkit[jaw] = 0.5;
        arkit[blink] = 0.75;
        let mut weights = vec![0.1, 0.2, 0.3, 0.4];
        binding.write(&arkit, &mut weights);
        assert_eq!(weights, vec![0.5, 0.2, 0.75, 0.4]);
    }
}
