//! # facetalk-bevy
//!
//! Lip-sync for [Bevy](https://bevy.org) 0.19: [`FacetalkPlugin`] drives the morph targets
//! ([`MorphWeights`]) of a glTF avatar by their ARKit names, from
//!
//! - a prepared clip ([`LipSyncClip`]: a [`Motion`](facetalk_core::Motion), e.g. animated
//!   offline by [`facetalk::SpeechModel::animate`]) played in step with its audio — the
//!   position of a playing `AudioPlayer`'s `AudioSink` (feature `audio`, `ClipClock::AudioOf`)
//!   or the clip's own clock on Bevy's [`Time`](bevy_time::Time) ([`ClipClock::Time`]); or
//! - a live stream of samples the game feeds (microphone, TTS) ([`LiveLipSync`]), animated by a
//!   [`facetalk::SpeechSession`] on Bevy's [`AsyncComputeTaskPool`](bevy_tasks::AsyncComputeTaskPool)
//!   so that a game frame never waits for the model. A live face runs behind the voice by the
//!   session's look-ahead ([`LiveLipSync::lookahead_ms`]: about 166 ms for the built-in model at
//!   16 kHz, about 30 ms more at other rates), plus the time the model takes per frame.
//!
//! Put the driver ([`LipSyncClip`] or [`LiveLipSync`]) on the avatar's root entity (for a glTF
//! scene, the entity with its `SceneRoot`): it drives every entity with [`MorphWeights`] among
//! that entity and its descendants. Each morph target is matched to an ARKit blendshape by its
//! name — read from the target's mesh ([`Mesh::morph_target_names`](bevy_mesh::Mesh::morph_target_names),
//! which Bevy's glTF loader fills from `mesh.extras.targetNames`) or from a [`MorphTargetNames`]
//! component — with the rules of [`facetalk::export::retarget::arkit_index`] (`jawOpen`,
//! `JawOpen`, `jaw_open`, `blendShape1.jawOpen`, `EyeBlink_L`, … in any case). The plugin never
//! writes targets that match no ARKit name: they keep their value (0 unless something else sets
//! them). The match is kept in an [`ArkitBinding`] component the plugin adds.
//!
//! ```
//! use bevy_app::App;
//! use bevy_ecs::prelude::*;
//! use bevy_mesh::morph::MorphWeights;
//! use facetalk_bevy::{FacetalkPlugin, LipSyncClip, MorphTargetNames};
//! use facetalk_core::Motion;
//!
//! let mut app = App::new();
//! app.add_plugins((bevy_time::TimePlugin, FacetalkPlugin));
//! let motion = Motion::new(30.0, vec!["jawOpen".into()], vec![vec![0.25], vec![0.5]])?;
//! let face = app
//!     .world_mut()
//!     .spawn((
//!         LipSyncClip::new(&motion)?,
//!         MorphWeights::new(vec![0.0, 0.0], None)?,
//!         MorphTargetNames(vec!["JawOpen".into(), "myCustomTarget".into()]),
//!     ))
//!     .id();
//! app.update();
//! let weights = app.world().get::<MorphWeights>(face).unwrap().weights();
//! assert_eq!(weights, &[0.25, 0.0]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Systems run in [`Update`], in the sets of [`FacetalkSystems`]. A glTF
//! animation playing `weights` on the same targets (Bevy's `AnimationPlayer`, in `PostUpdate`)
//! would overwrite them: play one or the other.

mod binding;
mod clip;
mod error;
mod live;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use bevy_mesh::morph::MorphWeights;

pub use binding::{ArkitBinding, MorphTargetNames};
pub use clip::{ClipClock, LipSyncClip};
pub use error::Error;
pub use live::{LiveFeed, LiveLipSync};

/// The ARKit-52 blendshape names, in the order of the weights [`LipSyncClip::weights`] and
/// [`LiveLipSync::weights`] return.
pub use facetalk_core::arkit::ARKIT_NAMES;

/// Adds the systems that bind morph targets to ARKit names and drive them from every
/// [`LipSyncClip`] and [`LiveLipSync`].
///
/// It needs Bevy's time ([`TimePlugin`](bevy_time::TimePlugin), in `MinimalPlugins` and
/// `DefaultPlugins`) for clips on [`ClipClock::Time`], and uses the async compute task pool
/// (`TaskPoolPlugin`) for live sessions.
#[derive(Clone, Copy, Debug, Default)]
pub struct FacetalkPlugin;

/// The plugin's system sets, run in this order in [`Update`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FacetalkSystems {
    /// Morph targets matched to ARKit names ([`ArkitBinding`] added or updated).
    Bind,
    /// Clips advanced on their clocks; live frames collected and audio sent to the model.
    Advance,
    /// The current weights written into [`MorphWeights`].
    Apply,
}

impl Plugin for FacetalkPlugin {
    fn build(&self, app: &mut App) {
        app.configure_sets(
            Update,
            (
                FacetalkSystems::Bind,
                FacetalkSystems::Advance,
                FacetalkSystems::Apply,
            )
                .chain(),
        )
        .add_systems(Update, binding::bind_targets.in_set(FacetalkSystems::Bind))
        .add_systems(
            Update,
            (clip::advance_clips, live::poll_live).in_set(FacetalkSystems::Advance),
        )
        .add_systems(Update, apply_weights.in_set(FacetalkSystems::Apply));
    }
}

/// Writes each driver's current ARKit weights into the bound morph weights of its entity and
/// its descendants.
fn apply_weights(
    mut clips: Query<(Entity, &mut LipSyncClip)>,
    mut lives: Query<(Entity, &mut LiveLipSync), Without<LipSyncClip>>,
    children: Query<&Children>,
    mut targets: Query<(&mut MorphWeights, &ArkitBinding)>,
) {
    for (entity, mut clip) in &mut clips {
        if clip.take_dirty() {
            drive(entity, clip.weights(), &children, &mut targets);
        }
    }
    for (entity, mut live) in &mut lives {
        if live.take_dirty() {
            drive(entity, live.weights(), &children, &mut targets);
        }
    }
}

/// `arkit` (canonical order) onto `root` and its descendants.
fn drive(
    root: Entity,
    arkit: &[f32],
    children: &Query<&Children>,
    targets: &mut Query<(&mut MorphWeights, &ArkitBinding)>,
) {
    for entity in std::iter::once(root).chain(children.iter_descendants(root)) {
        if let Ok((mut weights, binding)) = targets.get_mut(entity) {
            binding.write(arkit, weights.weights_mut());
        }
    }
}
