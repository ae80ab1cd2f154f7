//! Writing a head and its blendshape animation as a binary glTF (GLB) file.
//!
//! The file holds one node with one mesh (a primitive per material, each with its own vertices),
//! every morph target as sparse POSITION and NORMAL deltas, the target names in
//! `mesh.extras.targetNames` (read by Bevy, Fyrox, Blender and three.js), and, when a motion is
//! given, one animation whose LINEAR `weights` channel holds a keyframe per motion frame.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use serde_json::{Value, json};
use thiserror::Error;

use crate::mesh::Mesh;
use crate::morph::{MorphRig, MorphTarget};
use crate::motion::Motion;
use crate::output::write_atomic;

/// A GLB file could not be built or written.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum GltfError {
    /// Writing the file failed (nothing is left at the destination).
    #[error("{}: cannot write: {cause}", path.display())]
    Io {
        /// The destination.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// The data cannot be represented (too large, no frames, …).
    #[error("cannot export glTF: {0}")]
    Invalid(String),
}

/// Displacements below this (metres, or unit-normal components) are left out of sparse targets.
const SPARSE_EPSILON: f32 = 1e-7;

/// The GLB bytes of `rig`, animated by `motion` if given.
///
/// Motion channels are matched to the rig's targets by name, ignoring case; targets with no channel
/// stay at 0 and channels with no target are ignored (see [`Motion::remap`] to list them).
pub fn animation_glb(rig: &MorphRig, motion: Option<&Motion>) -> Result<Vec<u8>, GltfError> {
    let mut doc = Document::default();
    let node = doc.add_rig(rig)?;
    if let Some(motion) = motion {
        motion
            .validate()
            .map_err(|e| GltfError::Invalid(e.to_string()))?;
        doc.add_animation(node, rig, motion)?;
    }
    doc.into_glb()
}

/// Writes [`animation_glb`] to `path` atomically.
pub fn write_animation_glb(
    path: &Path,
    rig: &MorphRig,
    motion: Option<&Motion>,
) -> Result<(), GltfError> {
    let bytes = animation_glb(rig, motion)?;
    write_atomic(path, &bytes).map_err(|source| GltfError::Io {
        path: path.to_path_buf(),
        cause: source,
    })
}

/// A glTF document under construction with its binary chunk.
#[derive(Default)]
struct Document {
    root: json::Root,
    bin: Vec<u8>,
}

impl Document {
    /// Appends `bytes` (4-byte aligned) as a buffer view.
    fn view(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64(bytes.len() as u64),
            byte_offset: Some(USize64(offset as u64)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: None,
        })
    }

    fn accessor(
        &mut self,
        view: Option<json::Index<json::buffer::View>>,
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        bounds: Option<(Value, Value)>,
        sparse: Option<json::accessor::sparse::Sparse>,
    ) -> json::Index<json::Accessor> {
        let (min, max) = bounds.map_or((None, None), |(a, b)| (Some(a), Some(b)));
        self.root.push(json::Accessor {
            buffer_view: view,
            byte_offset: view.map(|_| USize64(0)),
            count: USize64(count as u64),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: None,
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized: false,
            sparse,
        })
    }

    fn vec3_accessor(
        &mut self,
        values: &[[f32; 3]],
        with_bounds: bool,
    ) -> json::Index<json::Accessor> {
        let view = self.view(
            f32_bytes(values.as_flattened()),
            Some(json::buffer::Target::ArrayBuffer),
        );
        let bounds = with_bounds.then(|| vec3_bounds(values.iter()));
        self.accessor(
            Some(view),
            values.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec3,
            bounds,
            None,
        )
    }

    /// A VEC3 accessor of `count` zeros overridden by `entries` (sorted local index, value).
    ///
    /// With no entries it still carries one explicit zero: the `gltf` crate (and so Bevy) rejects an
    /// accessor that has neither a buffer view nor sparse values, although the spec allows it.
    fn sparse_vec3_accessor(
        &mut self,
        count: usize,
        entries: &[(u32, [f32; 3])],
        with_bounds: bool,
    ) -> json::Index<json::Accessor> {
        const ZERO_ENTRY: [(u32, [f32; 3]); 1] = [(0, [0.0; 3])];
        let entries = if entries.is_empty() {
            &ZERO_ENTRY[..]
        } else {
            entries
        };
        let bounds = with_bounds.then(|| {
            let zero = [0.0f32; 3];
            let has_zeros = entries.len() < count;
            vec3_bounds(
                entries
                    .iter()
                    .map(|(_, v)| v)
                    .chain(has_zeros.then_some(&zero)),
            )
        });
        let sparse = {
            let indices: Vec<u32> = entries.iter().map(|(i, _)| *i).collect();
            let values: Vec<f32> = entries.iter().flat_map(|(_, v)| *v).collect();
            let index_view = self.view(u32_bytes(&indices), None);
            let value_view = self.view(f32_bytes(&values), None);
            json::accessor::sparse::Sparse {
                count: USize64(entries.len() as u64),
                indices: json::accessor::sparse::Indices {
                    buffer_view: index_view,
                    byte_offset: USize64(0),
                    component_type: Valid(json::accessor::IndexComponentType(
                        json::accessor::ComponentType::U32,
                    )),
                    extensions: None,
                    extras: None,
                },
                values: json::accessor::sparse::Values {
                    buffer_view: value_view,
                    byte_offset: USize64(0),
                    extensions: None,
                    extras: None,
                },
                extensions: None,
                extras: None,
            }
        };
        self.accessor(
            None,
            count,
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec3,
            bounds,
            Some(sparse),
        )
    }

    /// Adds the rig as a mesh on a new node of the scene; returns the node.
    fn add_rig(&mut self, rig: &MorphRig) -> Result<json::Index<json::Node>, GltfError> {
        let mesh = &rig.mesh;
        mesh.validate()
            .map_err(|e| GltfError::Invalid(e.to_string()))?;
        if u32::try_from(mesh.vertex_count()).is_err() {
            return Err(GltfError::Invalid("too many vertices for glTF".into()));
        }
        let materials: Vec<json::Index<json::Material>> = mesh
            .materials
            .iter()
            .map(|m| {
                self.root.push(json::Material {
                    name: Some(m.name.clone()),
                    pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                        base_color_factor: json::material::PbrBaseColorFactor(m.base_color),
                        metallic_factor: json::material::StrengthFactor(m.metallic),
                        roughness_factor: json::material::StrengthFactor(m.roughness),
                        ..Default::default()
                    },
                    ..Default::default()
                })
            })
            .collect();
        let normal_deltas = normal_deltas(rig);
        let mut primitives = Vec::new();
        for submesh in &mesh.submeshes {
            if submesh.indices.is_empty() {
                continue;
            }
            let used = used_vertices(&submesh.indices);
            let primitive = self.add_primitive(
                mesh,
                &used,
                &submesh.indices,
                &rig.targets,
                &normal_deltas,
                materials[submesh.material],
            );
            primitives.push(primitive);
        }
        let names: Vec<&str> = rig.target_names();
        let extras = (!names.is_empty())
            .then(|| serde_json::value::to_raw_value(&json!({ "targetNames": names })).ok())
            .flatten();
        let mesh_index = self.root.push(json::Mesh {
            extensions: None,
            extras,
            name: Some("head".into()),
            primitives,
            weights: (!rig.targets.is_empty()).then(|| vec![0.0; rig.targets.len()]),
        });
        let node = self.root.push(json::Node {
            mesh: Some(mesh_index),
            name: Some("head".into()),
            ..Default::default()
        });
        let scene = self.root.push(json::Scene {
            extensions: None,
            extras: None,
            name: Some("facetalk".into()),
            nodes: vec![node],
        });
        self.root.scene = Some(scene);
        Ok(node)
    }

    fn add_primitive(
        &mut self,
        mesh: &Mesh,
        used: &[u32],
        indices: &[u32],
        targets: &[MorphTarget],
        normal_deltas: &[Vec<(u32, [f32; 3])>],
        material: json::Index<json::Material>,
    ) -> json::mesh::Primitive {
        let local_of = |global: u32| used.binary_search(&global).map(|i| i as u32).ok();
        let positions: Vec<[f32; 3]> = used.iter().map(|&v| mesh.positions[v as usize]).collect();
        let normals: Vec<[f32; 3]> = used.iter().map(|&v| mesh.normals[v as usize]).collect();
        let mut attributes = BTreeMap::new();
        let position = self.vec3_accessor(&positions, true);
        attributes.insert(Valid(json::mesh::Semantic::Positions), position);
        let normal = self.vec3_accessor(&normals, false);
        attributes.insert(Valid(json::mesh::Semantic::Normals), normal);
        if let Some(uvs) = &mesh.uvs {
            let local: Vec<f32> = used.iter().flat_map(|&v| uvs[v as usize]).collect();
            let view = self.view(f32_bytes(&local), Some(json::buffer::Target::ArrayBuffer));
            let uv = self.accessor(
                Some(view),
                used.len(),
                json::accessor::ComponentType::F32,
                json::accessor::Type::Vec2,
                None,
                None,
            );
            attributes.insert(Valid(json::mesh::Semantic::TexCoords(0)), uv);
        }
        if let Some(colors) = &mesh.colors {
            let local: Vec<f32> = used.iter().flat_map(|&v| colors[v as usize]).collect();
            let view = self.view(f32_bytes(&local), Some(json::buffer::Target::ArrayBuffer));
            let color = self.accessor(
                Some(view),
                used.len(),
                json::accessor::ComponentType::F32,
                json::accessor::Type::Vec4,
                None,
                None,
            );
            attributes.insert(Valid(json::mesh::Semantic::Colors(0)), color);
        }
        let local_indices: Vec<u32> = indices.iter().filter_map(|&v| local_of(v)).collect();
        let index_view = self.view(
            u32_bytes(&local_indices),
            Some(json::buffer::Target::ElementArrayBuffer),
        );
        let index_accessor = self.accessor(
            Some(index_view),
            local_indices.len(),
            json::accessor::ComponentType::U32,
            json::accessor::Type::Scalar,
            None,
            None,
        );
        let morph_targets = targets
            .iter()
            .zip(normal_deltas)
            .map(|(target, normal_delta)| {
                let pos: Vec<(u32, [f32; 3])> = target
                    .indices
                    .iter()
                    .zip(&target.deltas)
                    .filter(|(_, d)| d.iter().any(|c| c.abs() > SPARSE_EPSILON))
                    .filter_map(|(&v, d)| local_of(v).map(|l| (l, *d)))
                    .collect();
                let nrm: Vec<(u32, [f32; 3])> = normal_delta
                    .iter()
                    .filter_map(|&(v, d)| local_of(v).map(|l| (l, d)))
                    .collect();
                json::mesh::MorphTarget {
                    positions: Some(self.sparse_vec3_accessor(used.len(), &pos, true)),
                    normals: Some(self.sparse_vec3_accessor(used.len(), &nrm, false)),
                    tangents: None,
                }
            })
            .collect::<Vec<_>>();
        json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: None,
            indices: Some(index_accessor),
            material: Some(material),
            mode: Valid(json::mesh::Mode::Triangles),
            targets: (!morph_targets.is_empty()).then_some(morph_targets),
        }
    }

    fn add_animation(
        &mut self,
        node: json::Index<json::Node>,
        rig: &MorphRig,
        motion: &Motion,
    ) -> Result<(), GltfError> {
        if rig.targets.is_empty() {
            return Err(GltfError::Invalid(
                "the head has no morph targets to animate".into(),
            ));
        }
        if motion.frames.is_empty() {
            return Err(GltfError::Invalid("the motion has no frames".into()));
        }
        let (frames, _) = motion.remap(&rig.target_names());
        let times: Vec<f32> = (0..frames.len()).map(|t| t as f32 / motion.fps).collect();
        let weights: Vec<f32> = frames.into_iter().flatten().collect();
        let time_view = self.view(f32_bytes(&times), None);
        let first = times[0];
        let last = times[times.len() - 1];
        let input = self.accessor(
            Some(time_view),
            times.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Scalar,
            Some((json!([first]), json!([last]))),
            None,
        );
        let weight_view = self.view(f32_bytes(&weights), None);
        let output = self.accessor(
            Some(weight_view),
            weights.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Scalar,
            None,
            None,
        );
        self.root.push(json::Animation {
            extensions: None,
            extras: None,
            name: Some("speech".into()),
            channels: vec![json::animation::Channel {
                sampler: json::Index::new(0),
                target: json::animation::Target {
                    extensions: None,
                    extras: None,
                    node,
                    path: Valid(json::animation::Property::MorphTargetWeights),
                },
                extensions: None,
                extras: None,
            }],
            samplers: vec![json::animation::Sampler {
                extensions: None,
                extras: None,
                input,
                interpolation: Valid(json::animation::Interpolation::Linear),
                output,
            }],
        });
        Ok(())
    }

    fn into_glb(mut self) -> Result<Vec<u8>, GltfError> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.root.asset = json::Asset {
            generator: Some(format!("facetalk {}", env!("CARGO_PKG_VERSION"))),
            ..Default::default()
        };
        self.root.buffers = vec![json::Buffer {
            byte_length: USize64(self.bin.len() as u64),
            name: None,
            uri: None,
            extensions: None,
            extras: None,
        }];
        let json_text = json::serialize::to_vec(&self.root)
            .map_err(|e| GltfError::Invalid(format!("JSON serialisation failed: {e}")))?;
        pack_glb(json_text, self.bin)
    }
}

/// A binary glTF file from its JSON chunk and binary chunk (both padded by the packer), refusing
/// files of 4 GiB or more, whose length the GLB header cannot hold.
pub fn pack_glb(json_chunk: Vec<u8>, bin_chunk: Vec<u8>) -> Result<Vec<u8>, GltfError> {
    let total =
        12 + 8 + json_chunk.len().next_multiple_of(4) + 8 + bin_chunk.len().next_multiple_of(4);
    let length = u32::try_from(total)
        .map_err(|_| GltfError::Invalid("the file would exceed 4 GiB".into()))?;
    gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length,
        },
        json: Cow::Owned(json_chunk),
        bin: Some(Cow::Owned(bin_chunk)),
    }
    .to_vec()
    .map_err(|e| GltfError::Invalid(format!("GLB packing failed: {e}")))
}

/// The sorted distinct vertices an index list uses.
fn used_vertices(indices: &[u32]) -> Vec<u32> {
    let mut used = indices.to_vec();
    used.sort_unstable();
    used.dedup();
    used
}

/// For each target, the change of each vertex normal when that target alone is at weight 1.
fn normal_deltas(rig: &MorphRig) -> Vec<Vec<(u32, [f32; 3])>> {
    let mesh = &rig.mesh;
    let rest = &mesh.normals;
    rig.targets
        .iter()
        .map(|target| {
            let mut posed = mesh.positions.clone();
            for (&i, d) in target.indices.iter().zip(&target.deltas) {
                let p = &mut posed[i as usize];
                *p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
            }
            mesh.normals_at(&posed)
                .iter()
                .zip(rest)
                .enumerate()
                .map(|(i, (n, r))| (i as u32, [n[0] - r[0], n[1] - r[1], n[2] - r[2]]))
                .filter(|(_, d)| d.iter().any(|c| c.abs() > SPARSE_EPSILON))
                .collect()
        })
        .collect()
}

fn vec3_bounds<'a>(values: impl Iterator<Item = &'a [f32; 3]>) -> (Value, Value) {
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for v in values {
        for c in 0..3 {
            min[c] = min[c].min(v[c]);
            max[c] = max[c].max(v[c]);
        }
    }
    (json!(min), json!(max))
}

fn f32_bytes(values: &[f32]) -> &[u8] {
    bytemuck::cast_slice(values)
}

fn u32_bytes(values: &[u32]) -> &[u8] {
    bytemuck::cast_slice(values)
}
