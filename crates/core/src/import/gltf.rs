//! glTF 2.0 / GLB heads: every mesh with morph targets in the default scene is merged into one
//! [`MorphRig`] in world space, with targets united by name (`mesh.extras.targetNames`).

use std::path::Path;

use base64::Engine as _;
use glam::{Mat3, Mat4, Vec3};

use super::ImportError;
use crate::mesh::{Material, Mesh, Submesh};
use crate::morph::{MorphRig, MorphTarget};

/// Loads a `.gltf` or `.glb` file as a morph rig.
///
/// All mesh instances of the default scene (or the first scene) that have morph targets are merged,
/// transformed to world space; if none has targets, all mesh instances are. Targets with the same
/// name on different meshes (an avatar's head, teeth and eyes) become one target. External buffers
/// are read relative to the file; `data:` URIs are decoded. Textures are not read.
pub fn load_gltf_rig(path: impl AsRef<Path>) -> Result<MorphRig, ImportError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        cause: source,
    })?;
    parse_gltf_rig(&bytes, path)
}

/// Parses glTF/GLB bytes as a morph rig; `path` names the file in errors and anchors relative URIs.
pub fn parse_gltf_rig(bytes: &[u8], path: &Path) -> Result<MorphRig, ImportError> {
    let document = open_gltf(bytes, path)?;
    let buffers = load_buffers(&document, path)?;
    let instances = mesh_instances(&document);
    if instances.is_empty() {
        return Err(ImportError::invalid(path, "the file contains no mesh"));
    }
    let with_targets: Vec<_> = instances
        .iter()
        .filter(|(mesh, _)| mesh.primitives().any(|p| p.morph_targets().len() > 0))
        .cloned()
        .collect();
    let chosen = if with_targets.is_empty() {
        instances
    } else {
        with_targets
    };

    let mut builder = RigBuilder::default();
    for (mesh, world) in &chosen {
        let names = target_names(mesh);
        for primitive in mesh.primitives() {
            builder.add_primitive(&primitive, *world, &names, &buffers, path)?;
        }
    }
    builder.finish(path)
}

/// Parses glTF JSON or GLB bytes; `path` names them in errors.
pub fn open_gltf(bytes: &[u8], path: &Path) -> Result<gltf::Gltf, ImportError> {
    // A GLB header that declares less than its own 12 bytes makes gltf 1.4 subtract past zero
    // (a panic where overflow checks are on), so it is refused here first.
    if let Some(header) = bytes.get(..12).filter(|h| h.starts_with(b"glTF")) {
        let length = u32::from_le_bytes([header[8], header[9], header[10], header[11]]);
        if length < 12 {
            return Err(ImportError::invalid(
                path,
                format!("the GLB header declares {length} bytes, less than the header itself"),
            ));
        }
    }
    check_position_accessors(bytes, path)?;
    let document = gltf::Gltf::from_slice(bytes).map_err(|source| ImportError::Gltf {
        path: path.to_path_buf(),
        cause: source,
    })?;
    check_animation_targets(document.as_json(), path)?;
    Ok(document)
}

/// Refuses an animation channel whose target node does not exist or whose target property is
/// not one glTF defines: gltf-json 1.4 does not validate channel targets, and gltf's accessors
/// for them unwrap (a panic).
fn check_animation_targets(root: &gltf::json::Root, path: &Path) -> Result<(), ImportError> {
    use gltf::json::validation::Checked;
    for (a, animation) in root.animations.iter().enumerate() {
        for (c, channel) in animation.channels.iter().enumerate() {
            let node = channel.target.node.value();
            let problem = if node >= root.nodes.len() {
                format!("targets node {node}, but there are {}", root.nodes.len())
            } else if !matches!(channel.target.path, Checked::Valid(_)) {
                "targets a property glTF does not define".to_string()
            } else {
                continue;
            };
            return Err(ImportError::invalid(
                path,
                format!("animation {a}, channel {c} {problem}"),
            ));
        }
    }
    Ok(())
}

/// Refuses a primitive whose POSITION names an accessor that does not exist: gltf-json 1.4's
/// validation indexes the accessors with it unchecked (a panic). Anything else is left to gltf.
fn check_position_accessors(bytes: &[u8], path: &Path) -> Result<(), ImportError> {
    let json = match gltf::binary::Glb::from_slice(bytes) {
        Ok(glb) => glb.json,
        Err(_) => std::borrow::Cow::Borrowed(bytes),
    };
    // Read as gltf reads it: serde_json skips the strings of unknown keys without checking
    // their UTF-8, so invalid bytes are replaced rather than refused here.
    let Ok(root) = serde_json::from_str::<serde_json::Value>(&String::from_utf8_lossy(&json))
    else {
        return Ok(());
    };
    let accessors = root["accessors"].as_array().map_or(0, Vec::len);
    let meshes = root["meshes"].as_array().into_iter().flatten();
    for (m, mesh) in meshes.enumerate() {
        let primitives = mesh["primitives"].as_array().into_iter().flatten();
        for (p, primitive) in primitives.enumerate() {
            if let Some(index) = primitive["attributes"]["POSITION"].as_u64()
                && index >= accessors as u64
            {
                return Err(ImportError::invalid(
                    path,
                    format!(
                        "mesh {m}, primitive {p}: POSITION refers to accessor {index}, but there are {accessors}"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The bytes of every buffer of the document.
pub(super) fn load_buffers(
    document: &gltf::Gltf,
    path: &Path,
) -> Result<Vec<Vec<u8>>, ImportError> {
    document
        .buffers()
        .map(|buffer| {
            let data = match buffer.source() {
                gltf::buffer::Source::Bin => document.blob.clone().ok_or_else(|| {
                    ImportError::invalid(path, "buffer refers to a missing GLB BIN chunk")
                })?,
                gltf::buffer::Source::Uri(uri) => read_uri(uri, path)?,
            };
            if data.len() < buffer.length() {
                return Err(ImportError::invalid(
                    path,
                    format!(
                        "buffer {} holds {} bytes, declares {}",
                        buffer.index(),
                        data.len(),
                        buffer.length()
                    ),
                ));
            }
            Ok(data)
        })
        .collect()
}

fn read_uri(uri: &str, path: &Path) -> Result<Vec<u8>, ImportError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let encoded = rest
            .split_once(";base64,")
            .map(|(_, data)| data)
            .ok_or_else(|| ImportError::invalid(path, "a data URI is not base64-encoded"))?;
        return base64::engine::general_purpose::STANDARD
            .decode(encoded)
            .map_err(|e| ImportError::invalid(path, format!("bad base64 buffer: {e}")));
    }
    // A URI reference relative to the file (RFC 3986, percent-encoded); schemes (`http:`,
    // `file:`) and absolute paths are refused, so an avatar reads only files beside it.
    let refuse = |why: &str| ImportError::invalid(path, format!("buffer URI `{uri}`: {why}"));
    let scheme = uri.split_once(':').is_some_and(|(s, _)| !s.contains('/'));
    if scheme || uri.starts_with('/') || uri.starts_with('\\') {
        return Err(refuse(
            "only data: URIs and paths relative to the file are read",
        ));
    }
    let relative = percent_encoding::percent_decode_str(uri)
        .decode_utf8()
        .map_err(|_| refuse("not UTF-8 once percent-decoded"))?;
    let file = path.parent().unwrap_or(Path::new(".")).join(&*relative);
    let io_error = |cause| ImportError::Io {
        path: file.clone(),
        cause,
    };
    // Only regular files: a device or a pipe could be read without end.
    if !std::fs::metadata(&file).map_err(io_error)?.is_file() {
        return Err(refuse("not a regular file"));
    }
    std::fs::read(&file).map_err(io_error)
}

/// Checks that every accessor of `primitive` that the import reads holds what gltf's readers
/// assume (they would panic or misread otherwise).
fn check_primitive(primitive: &gltf::Primitive<'_>, path: &Path) -> Result<(), ImportError> {
    use gltf::Semantic;
    use gltf::accessor::{DataType, Dimensions};
    const FLOAT: &[DataType] = &[DataType::F32];
    const UNORM: &[DataType] = &[DataType::U8, DataType::U16, DataType::F32];
    for (semantic, accessor) in primitive.attributes() {
        match semantic {
            Semantic::Positions | Semantic::Normals => {
                check_accessor(
                    &accessor,
                    &[Dimensions::Vec3],
                    FLOAT,
                    "a vertex attribute",
                    path,
                )?;
            }
            Semantic::TexCoords(0) => {
                check_accessor(
                    &accessor,
                    &[Dimensions::Vec2],
                    UNORM,
                    "texture coordinates",
                    path,
                )?;
            }
            Semantic::Colors(0) => check_accessor(
                &accessor,
                &[Dimensions::Vec3, Dimensions::Vec4],
                UNORM,
                "vertex colours",
                path,
            )?,
            _ => {}
        }
    }
    if let Some(indices) = primitive.indices() {
        check_accessor(
            &indices,
            &[Dimensions::Scalar],
            &[DataType::U8, DataType::U16, DataType::U32],
            "triangle indices",
            path,
        )?;
    }
    for target in primitive.morph_targets() {
        for accessor in [target.positions(), target.normals(), target.tangents()]
            .into_iter()
            .flatten()
        {
            check_accessor(
                &accessor,
                &[Dimensions::Vec3],
                FLOAT,
                "a morph target",
                path,
            )?;
        }
    }
    Ok(())
}

/// Checks that `accessor` (holding `what`) has elements, one of `dimensions` and one of
/// `types`, and that its elements (and a sparse part's indices and values) lie within their
/// buffer views at their strides.
pub(super) fn check_accessor(
    accessor: &gltf::Accessor<'_>,
    dimensions: &[gltf::accessor::Dimensions],
    types: &[gltf::accessor::DataType],
    what: &str,
    path: &Path,
) -> Result<(), ImportError> {
    let index = accessor.index();
    // glTF requires at least one element; gltf 1.4's reader subtracts one from the count.
    if accessor.count() == 0 {
        return Err(ImportError::invalid(
            path,
            format!("accessor {index} ({what}) has no elements"),
        ));
    }
    if !dimensions.contains(&accessor.dimensions()) || !types.contains(&accessor.data_type()) {
        return Err(ImportError::invalid(
            path,
            format!(
                "accessor {index} ({what}) holds {:?} of {:?}, expected {dimensions:?} of {types:?}",
                accessor.dimensions(),
                accessor.data_type()
            ),
        ));
    }
    // gltf's reader computes where the last element ends unchecked (`(count − 1)·stride + size`,
    // which overflows for huge counts and underflows for none): the counts must fit their views.
    let (size, count) = (accessor.size(), accessor.count());
    if let Some(view) = accessor.view() {
        fits(&view, size, count, accessor.offset(), index, what, path)?;
    }
    if let Some(sparse) = accessor.sparse() {
        let (indices, values) = (sparse.indices(), sparse.values());
        let n = sparse.count();
        let index_size = indices.index_type().size();
        fits(
            &indices.view(),
            index_size,
            n,
            indices.offset(),
            index,
            what,
            path,
        )?;
        fits(&values.view(), size, n, values.offset(), index, what, path)?;
    }
    Ok(())
}

/// Checks that `count` elements of `size` bytes from `offset` lie within `view`, at its stride
/// (which must not be shorter than an element).
fn fits(
    view: &gltf::buffer::View<'_>,
    size: usize,
    count: usize,
    offset: usize,
    index: usize,
    what: &str,
    path: &Path,
) -> Result<(), ImportError> {
    let stride = view.stride().unwrap_or(size);
    let end = count
        .checked_sub(1)
        .and_then(|last| last.checked_mul(stride))
        .and_then(|at| at.checked_add(offset))
        .and_then(|at| at.checked_add(size));
    let problem = if count == 0 {
        "has no elements".to_string()
    } else if stride < size {
        format!(
            "reads buffer view {} at a stride shorter than its {size}-byte elements",
            view.index()
        )
    } else if end.is_none_or(|end| end > view.length()) {
        format!(
            "claims {count} elements, more than buffer view {} holds",
            view.index()
        )
    } else {
        return Ok(());
    };
    Err(ImportError::invalid(
        path,
        format!("accessor {index} ({what}) {problem}"),
    ))
}

/// Every (mesh, world transform) reachable from the default scene (or the first scene, or, with no
/// scene, from every root node).
fn mesh_instances(document: &gltf::Gltf) -> Vec<(gltf::Mesh<'_>, Mat4)> {
    let roots: Vec<gltf::Node<'_>> = match document
        .default_scene()
        .or_else(|| document.scenes().next())
    {
        Some(scene) => scene.nodes().collect(),
        None => {
            let children: std::collections::HashSet<usize> = document
                .nodes()
                .flat_map(|n| n.children().map(|c| c.index()).collect::<Vec<_>>())
                .collect();
            document
                .nodes()
                .filter(|n| !children.contains(&n.index()))
                .collect()
        }
    };
    let mut out = Vec::new();
    let mut stack: Vec<(gltf::Node<'_>, Mat4, usize)> = roots
        .into_iter()
        .rev()
        .map(|n| (n, Mat4::IDENTITY, 0))
        .collect();
    while let Some((node, parent, depth)) = stack.pop() {
        // glTF node graphs are trees; the depth bound guards against malformed cyclic files.
        if depth > 256 {
            continue;
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            out.push((mesh, world));
        }
        for child in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((child, world, depth + 1));
        }
    }
    out
}

/// `mesh.extras.targetNames`, if present and well-formed.
pub(super) fn target_names(mesh: &gltf::Mesh<'_>) -> Vec<String> {
    #[derive(serde::Deserialize)]
    struct Extras {
        #[serde(rename = "targetNames")]
        target_names: Vec<String>,
    }
    mesh.extras()
        .as_ref()
        .and_then(|raw| serde_json::from_str::<Extras>(raw.get()).ok())
        .map(|e| e.target_names)
        .unwrap_or_default()
}

/// Accumulates primitives into one mesh and name-united targets.
#[derive(Default)]
struct RigBuilder {
    mesh: Mesh,
    /// Dense deltas per target name, over the vertices added so far.
    targets: Vec<(String, Vec<[f32; 3]>)>,
    material_of_index: Vec<(Option<usize>, usize)>,
    any_uvs_missing: bool,
    uvs: Vec<[f32; 2]>,
    any_colors: bool,
    colors: Vec<[f32; 4]>,
}

impl RigBuilder {
    fn add_primitive(
        &mut self,
        primitive: &gltf::Primitive<'_>,
        world: Mat4,
        names: &[String],
        buffers: &[Vec<u8>],
        path: &Path,
    ) -> Result<(), ImportError> {
        if primitive.mode() != gltf::mesh::Mode::Triangles {
            return Ok(());
        }
        check_primitive(primitive, path)?;
        let reader = primitive.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
        let positions: Vec<[f32; 3]> = reader
            .read_positions()
            .ok_or_else(|| ImportError::invalid(path, "a primitive has no POSITION attribute"))?
            .collect();
        let count = positions.len();
        let base = self.mesh.positions.len();
        let normal_matrix = Mat3::from_mat4(world).inverse().transpose();
        let linear = Mat3::from_mat4(world);
        self.mesh.positions.extend(
            positions
                .iter()
                .map(|p| world.transform_point3(Vec3::from(*p)).to_array()),
        );
        let normals: Option<Vec<[f32; 3]>> = reader.read_normals().map(Iterator::collect);
        match normals {
            Some(n) if n.len() == count => self.mesh.normals.extend(n.iter().map(|v| {
                (normal_matrix * Vec3::from(*v))
                    .try_normalize()
                    .unwrap_or(Vec3::Z)
                    .to_array()
            })),
            _ => self
                .mesh
                .normals
                .extend(std::iter::repeat_n([0.0; 3], count)),
        }
        match reader
            .read_tex_coords(0)
            .map(|t| t.into_f32().collect::<Vec<_>>())
        {
            Some(uv) if uv.len() == count => self.uvs.extend(uv),
            _ => {
                self.any_uvs_missing = true;
                self.uvs.extend(std::iter::repeat_n([0.0; 2], count));
            }
        }
        match reader
            .read_colors(0)
            .map(|c| c.into_rgba_f32().collect::<Vec<_>>())
        {
            Some(colors) if colors.len() == count => {
                self.any_colors = true;
                self.colors.extend(colors);
            }
            _ => self.colors.extend(std::iter::repeat_n([1.0; 4], count)),
        }
        let too_many = || ImportError::invalid(path, "the meshes have more than 2^32 vertices");
        let end = u32::try_from(base + count).map_err(|_| too_many())?;
        let local: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..count as u32).collect(),
        };
        if !local.len().is_multiple_of(3) {
            return Err(ImportError::invalid(
                path,
                "a triangle primitive has a partial triangle",
            ));
        }
        if let Some(bad) = local.iter().find(|&&i| i as usize >= count) {
            return Err(ImportError::invalid(
                path,
                format!("a primitive refers to vertex {bad} of {count}"),
            ));
        }
        let offset = end - count as u32;
        let indices = local.into_iter().map(|i| i + offset).collect();
        let material = self.material_for(primitive);
        self.mesh.submeshes.push(Submesh { material, indices });

        for target in &mut self.targets {
            target.1.extend(std::iter::repeat_n([0.0; 3], count));
        }
        for (t, (deltas, _, _)) in reader.read_morph_targets().enumerate() {
            let name = names
                .get(t)
                .cloned()
                .unwrap_or_else(|| format!("target_{t}"));
            let slot = match self.targets.iter().position(|(n, _)| *n == name) {
                Some(slot) => slot,
                None => {
                    self.targets.push((name, vec![[0.0; 3]; base + count]));
                    self.targets.len() - 1
                }
            };
            if let Some(deltas) = deltas {
                for (i, d) in deltas.take(count).enumerate() {
                    self.targets[slot].1[base + i] = (linear * Vec3::from(d)).to_array();
                }
            }
        }
        Ok(())
    }

    fn material_for(&mut self, primitive: &gltf::Primitive<'_>) -> usize {
        let material = primitive.material();
        let key = material.index();
        if let Some((_, slot)) = self.material_of_index.iter().find(|(k, _)| *k == key) {
            return *slot;
        }
        let pbr = material.pbr_metallic_roughness();
        let name = material
            .name()
            .map(str::to_string)
            .unwrap_or_else(|| format!("material_{}", self.mesh.materials.len()));
        self.mesh.materials.push(Material {
            name,
            base_color: pbr.base_color_factor(),
            metallic: pbr.metallic_factor(),
            roughness: pbr.roughness_factor(),
        });
        let slot = self.mesh.materials.len() - 1;
        self.material_of_index.push((key, slot));
        slot
    }

    fn finish(mut self, path: &Path) -> Result<MorphRig, ImportError> {
        if self.mesh.positions.is_empty() {
            return Err(ImportError::invalid(path, "the meshes have no triangles"));
        }
        if !self.any_uvs_missing {
            self.mesh.uvs = Some(self.uvs);
        }
        if self.any_colors {
            self.mesh.colors = Some(self.colors);
        }
        let computed = self.mesh.normals_at(&self.mesh.positions);
        for (n, c) in self.mesh.normals.iter_mut().zip(computed) {
            if *n == [0.0; 3] {
                *n = c;
            }
        }
        let targets = self
            .targets
            .into_iter()
            .map(|(name, dense)| MorphTarget::from_dense(name, &dense, 0.0))
            .collect();
        MorphRig::new(self.mesh, targets).map_err(|e| ImportError::invalid(path, e.0))
    }
}
