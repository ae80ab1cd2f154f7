//! Triangle meshes with material groups, and their smooth vertex normals.

use thiserror::Error;

/// A mesh that is not internally consistent.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("invalid mesh: {0}")]
pub struct MeshError(pub String);

/// A surface material: enough for a viewer or a glTF writer to tell skin, eyes, teeth and tongue apart.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// The material's name (`skin`, `eyes`, `teeth`, `tongue` on the default head).
    pub name: String,
    /// Linear RGBA base colour.
    pub base_color: [f32; 4],
    /// Metalness, 0–1.
    pub metallic: f32,
    /// Perceptual roughness, 0–1.
    pub roughness: f32,
}

impl Material {
    /// A plain dielectric material.
    pub fn new(name: impl Into<String>, base_color: [f32; 4], roughness: f32) -> Self {
        Self {
            name: name.into(),
            base_color,
            metallic: 0.0,
            roughness,
        }
    }
}

/// The triangles drawn with one material.
#[derive(Clone, Debug, PartialEq)]
pub struct Submesh {
    /// Index into [`Mesh::materials`].
    pub material: usize,
    /// Vertex indices, three per triangle.
    pub indices: Vec<u32>,
}

/// An indexed triangle mesh: shared vertex attributes and one index list per material.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (metres for facetalk's heads; +Y up, facing +Z).
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<[f32; 3]>,
    /// Texture coordinates, one per position, if the mesh has them.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Linear RGBA vertex colours multiplying the material colour (lip tint, iris), if any.
    pub colors: Option<Vec<[f32; 4]>>,
    /// The triangles, grouped by material.
    pub submeshes: Vec<Submesh>,
    /// The materials the submeshes refer to.
    pub materials: Vec<Material>,
}

impl Mesh {
    /// A single-material mesh from positions and triangle indices, with smooth normals computed
    /// and the result validated.
    pub fn from_triangles(
        positions: Vec<[f32; 3]>,
        indices: Vec<u32>,
        material: Material,
    ) -> Result<Self, MeshError> {
        let mut mesh = Self {
            positions,
            normals: Vec::new(),
            uvs: None,
            colors: None,
            submeshes: vec![Submesh {
                material: 0,
                indices,
            }],
            materials: vec![material],
        };
        // Normals need in-range indices: validate the indices before computing them.
        mesh.normals = vec![[0.0, 0.0, 1.0]; mesh.positions.len()];
        mesh.validate()?;
        mesh.recompute_normals();
        Ok(mesh)
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// All triangles of all submeshes.
    pub fn triangles(&self) -> impl Iterator<Item = [u32; 3]> + '_ {
        self.submeshes
            .iter()
            .flat_map(|s| s.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]))
    }

    /// Checks that attribute counts agree, indices are in range and triangles are whole.
    pub fn validate(&self) -> Result<(), MeshError> {
        let n = self.positions.len();
        if self.normals.len() != n {
            return Err(MeshError(format!(
                "{} normals for {n} positions",
                self.normals.len()
            )));
        }
        if let Some(uvs) = &self.uvs
            && uvs.len() != n
        {
            return Err(MeshError(format!("{} UVs for {n} positions", uvs.len())));
        }
        if let Some(colors) = &self.colors
            && colors.len() != n
        {
            return Err(MeshError(format!(
                "{} colours for {n} positions",
                colors.len()
            )));
        }
        for (i, s) in self.submeshes.iter().enumerate() {
            if s.indices.len() % 3 != 0 {
                return Err(MeshError(format!(
                    "submesh {i} has {} indices, not a multiple of 3",
                    s.indices.len()
                )));
            }
            if s.material >= self.materials.len() {
                return Err(MeshError(format!(
                    "submesh {i} uses material {} of {}",
                    s.material,
                    self.materials.len()
                )));
            }
            if let Some(&bad) = s.indices.iter().find(|&&v| v as usize >= n) {
                return Err(MeshError(format!(
                    "submesh {i} refers to vertex {bad} of {n}"
                )));
            }
        }
        if self.positions.iter().flatten().any(|v| !v.is_finite()) {
            return Err(MeshError("a vertex position is not finite".into()));
        }
        Ok(())
    }

    /// Area-weighted smooth normals of this mesh's triangles at other `positions` (a deformed pose).
    pub fn normals_at(&self, positions: &[[f32; 3]]) -> Vec<[f32; 3]> {
        vertex_normals(positions, self.triangles())
    }

    /// Recomputes [`Mesh::normals`] from the positions.
    pub fn recompute_normals(&mut self) {
        self.normals = self.normals_at(&self.positions);
    }
}

/// Area-weighted smooth vertex normals: each vertex gets the normalised sum of the (unnormalised)
/// normals of the triangles around it. A vertex in no triangle, or only in degenerate ones, gets +Z.
///
/// Triangle indices must be in range for `positions`.
pub fn vertex_normals(
    positions: &[[f32; 3]],
    triangles: impl Iterator<Item = [u32; 3]>,
) -> Vec<[f32; 3]> {
    let mut sums = vec![glam::Vec3::ZERO; positions.len()];
    for [a, b, c] in triangles {
        let (a, b, c) = (a as usize, b as usize, c as usize);
        let pa = glam::Vec3::from(positions[a]);
        let face = (glam::Vec3::from(positions[b]) - pa).cross(glam::Vec3::from(positions[c]) - pa);
        sums[a] += face;
        sums[b] += face;
        sums[c] += face;
    }
    sums.into_iter()
        .map(|n| n.try_normalize().unwrap_or(glam::Vec3::Z).to_array())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Mesh {
        Mesh::from_triangles(
            vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]],
            vec![0, 1, 2, 0, 2, 3],
            Material::new("skin", [1.0; 4], 0.5),
        )
        .unwrap()
    }

    #[test]
    fn flat_quad_faces_plus_z() {
        let mesh = quad();
        mesh.validate().unwrap();
        for n in &mesh.normals {
            assert_eq!(*n, [0.0, 0.0, 1.0]);
        }
    }

    #[test]
    fn validation_finds_bad_indices() {
        let mut mesh = quad();
        mesh.submeshes[0].indices[0] = 9;
        assert!(mesh.validate().unwrap_err().0.contains("vertex 9"));
        let mut mesh = quad();
        mesh.submeshes[0].indices.pop();
        assert!(mesh.validate().is_err());
        let bad = Mesh::from_triangles(
            vec![[0.0; 3]],
            vec![0, 0, 5],
            Material::new("m", [1.0; 4], 0.5),
        );
        assert!(bad.is_err());
    }
}
