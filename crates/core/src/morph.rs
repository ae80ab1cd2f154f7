//! Deformation of a face mesh: sparse morph targets (`V = T + Σ wᵢ·Δᵢ`, the ARKit path) and per-frame
//! vertex offsets (template + offsets, the FLAME/VOCASET path).

use crate::mesh::{Mesh, MeshError};

/// One blendshape as sparse per-vertex displacements.
#[derive(Clone, Debug, PartialEq)]
pub struct MorphTarget {
    /// The target's name (an ARKit name on ARKit rigs).
    pub name: String,
    /// The displaced vertices, strictly increasing.
    pub indices: Vec<u32>,
    /// The displacement of each listed vertex at weight 1.
    pub deltas: Vec<[f32; 3]>,
}

impl MorphTarget {
    /// A sparse target from a dense delta per vertex, keeping vertices whose displacement exceeds
    /// `threshold` in any coordinate.
    pub fn from_dense(name: impl Into<String>, dense: &[[f32; 3]], threshold: f32) -> Self {
        let (indices, deltas) = dense
            .iter()
            .enumerate()
            .filter(|(_, d)| d.iter().any(|c| c.abs() > threshold))
            .map(|(i, d)| (i as u32, *d))
            .unzip();
        Self {
            name: name.into(),
            indices,
            deltas,
        }
    }

    /// The dense displacement of every vertex of a mesh with `vertex_count` vertices.
    pub fn to_dense(&self, vertex_count: usize) -> Vec<[f32; 3]> {
        let mut dense = vec![[0.0; 3]; vertex_count];
        for (&i, d) in self.indices.iter().zip(&self.deltas) {
            dense[i as usize] = *d;
        }
        dense
    }

    /// Largest displacement length of any vertex.
    pub fn max_displacement(&self) -> f32 {
        self.deltas
            .iter()
            .map(|d| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt())
            .fold(0.0, f32::max)
    }
}

/// A mesh with named morph targets: a rig that per-frame blendshape weights pose.
#[derive(Clone, Debug, PartialEq)]
pub struct MorphRig {
    /// The rest mesh.
    pub mesh: Mesh,
    /// The blendshapes, in the order weights refer to them.
    pub targets: Vec<MorphTarget>,
}

impl MorphRig {
    /// A rig after checking that the mesh is valid and every target refers to its vertices.
    pub fn new(mesh: Mesh, targets: Vec<MorphTarget>) -> Result<Self, MeshError> {
        mesh.validate()?;
        let n = mesh.vertex_count();
        for t in &targets {
            if t.indices.len() != t.deltas.len() {
                return Err(MeshError(format!(
                    "target `{}` has {} indices and {} deltas",
                    t.name,
                    t.indices.len(),
                    t.deltas.len()
                )));
            }
            if t.indices.windows(2).any(|w| w[0] >= w[1]) {
                return Err(MeshError(format!(
                    "target `{}` has unsorted or repeated vertex indices",
                    t.name
                )));
            }
            if let Some(&bad) = t.indices.last().filter(|&&i| i as usize >= n) {
                return Err(MeshError(format!(
                    "target `{}` moves vertex {bad} of {n}",
                    t.name
                )));
            }
            if t.deltas.iter().flatten().any(|v| !v.is_finite()) {
                return Err(MeshError(format!(
                    "target `{}` has a non-finite delta",
                    t.name
                )));
            }
        }
        Ok(Self { mesh, targets })
    }

    /// The target names in weight order.
    pub fn target_names(&self) -> Vec<&str> {
        self.targets.iter().map(|t| t.name.as_str()).collect()
    }

    /// Index of the target called `name` (ASCII case-insensitive).
    pub fn target_index(&self, name: &str) -> Option<usize> {
        self.targets
            .iter()
            .position(|t| t.name.eq_ignore_ascii_case(name))
    }

    /// Vertex positions for one frame of weights (one per target): `V = T + Σ wᵢ·Δᵢ`.
    ///
    /// Missing trailing weights count as 0; extra weights are an error.
    pub fn pose(&self, weights: &[f32]) -> Result<Vec<[f32; 3]>, MeshError> {
        let mut out = Vec::new();
        self.pose_into(weights, &mut out)?;
        Ok(out)
    }

    /// [`MorphRig::pose`] into a reused buffer.
    pub fn pose_into(&self, weights: &[f32], out: &mut Vec<[f32; 3]>) -> Result<(), MeshError> {
        if weights.len() > self.targets.len() {
            return Err(MeshError(format!(
                "{} weights for {} targets",
                weights.len(),
                self.targets.len()
            )));
        }
        out.clear();
        out.extend_from_slice(&self.mesh.positions);
        for (target, &w) in self.targets.iter().zip(weights) {
            if w == 0.0 {
                continue;
            }
            for (&i, d) in target.indices.iter().zip(&target.deltas) {
                let p = &mut out[i as usize];
                p[0] += w * d[0];
                p[1] += w * d[1];
                p[2] += w * d[2];
            }
        }
        Ok(())
    }
}

/// Template plus per-vertex offsets: `offsets` holds `x, y, z` for each template vertex.
pub fn apply_vertex_offsets(
    template: &[[f32; 3]],
    offsets: &[f32],
) -> Result<Vec<[f32; 3]>, MeshError> {
    if offsets.len() != template.len() * 3 {
        return Err(MeshError(format!(
            "{} offsets for {} vertices (need {})",
            offsets.len(),
            template.len(),
            template.len() * 3
        )));
    }
    Ok(template
        .iter()
        .zip(offsets.chunks_exact(3))
        .map(|(t, o)| [t[0] + o[0], t[1] + o[1], t[2] + o[2]])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Material;

    fn rig() -> MorphRig {
        let mesh = Mesh::from_triangles(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]],
            vec![0, 1, 2],
            Material::new("skin", [1.0; 4], 0.5),
        )
        .unwrap();
        let up = MorphTarget::from_dense("up", &[[0., 0., 0.], [0., 0., 0.], [0., 0., 1.]], 0.0);
        let side =
            MorphTarget::from_dense("side", &[[1., 0., 0.], [0., 0., 0.], [1., 0., 0.]], 0.0);
        MorphRig::new(mesh, vec![up, side]).unwrap()
    }

    #[test]
    fn pose_sums_weighted_deltas() {
        let rig = rig();
        assert_eq!(rig.targets[0].indices, vec![2]);
        let posed = rig.pose(&[0.5, 2.0]).unwrap();
        assert_eq!(posed, vec![[2., 0., 0.], [1., 0., 0.], [2., 1., 0.5]]);
        assert_eq!(rig.pose(&[]).unwrap(), rig.mesh.positions);
        assert!(rig.pose(&[0.0; 3]).is_err());
        assert_eq!(rig.target_index("SIDE"), Some(1));
    }

    #[test]
    fn rig_rejects_out_of_range_targets() {
        let rig = rig();
        let bad = MorphTarget {
            name: "bad".into(),
            indices: vec![7],
            deltas: vec![[0.0; 3]],
        };
        assert!(MorphRig::new(rig.mesh.clone(), vec![bad]).is_err());
    }

    #[test]
    fn offsets_add_to_template() {
        let t = [[1.0, 2.0, 3.0]];
        assert_eq!(
            apply_vertex_offsets(&t, &[1.0, 1.0, 1.0]).unwrap(),
            vec![[2., 3., 4.]]
        );
        assert!(apply_vertex_offsets(&t, &[1.0]).is_err());
    }
}
