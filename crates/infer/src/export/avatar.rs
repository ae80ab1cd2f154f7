//! Driving a user's own glTF avatar: every mesh with morph targets gets an animation channel whose
//! weights come from the motion, matched by target name ([`super::retarget`]). Everything else in
//! the file (materials, textures, skins, other animations, extensions) is kept byte for byte; the
//! keyframes are appended to the GLB's binary chunk.

use std::borrow::Cow;
use std::path::Path;

use facetalk_core::Motion;
use facetalk_core::arkit::ARKIT_NAMES;
use facetalk_core::gltf_export::pack_glb;
use facetalk_core::import::open_gltf;
use serde_json::{Value, json};

use super::ExportError;
use super::retarget::Retarget;

/// How one mesh of the avatar was driven.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MeshReport {
    /// The mesh's name (or `mesh <index>`).
    pub mesh: String,
    /// Its target matching.
    pub retarget: Retarget,
}

/// The avatar GLB `bytes` (read from `path`, named in errors) with a new animation `facetalk`
/// playing `motion`, and what was matched.
pub fn animate_avatar(
    bytes: &[u8],
    path: &Path,
    motion: &Motion,
) -> Result<(Vec<u8>, Vec<MeshReport>), ExportError> {
    let invalid = |detail: String| ExportError::Invalid {
        path: path.to_path_buf(),
        detail,
    };
    open_gltf(bytes, path).map_err(|e| invalid(format!("not a valid glTF: {e}")))?;
    let glb = gltf::binary::Glb::from_slice(bytes)
        .map_err(|_| invalid("only binary glTF (.glb) avatars can be written back".into()))?;
    let mut root: Value =
        serde_json::from_slice(&glb.json).map_err(|e| invalid(format!("bad glTF JSON: {e}")))?;
    let mut bin = glb.bin.map(Cow::into_owned).unwrap_or_default();
    if motion.frames.is_empty() {
        return Err(invalid("the motion has no frames".into()));
    }
    if root["buffers"]
        .get(0)
        .is_some_and(|b| b.get("uri").is_some())
    {
        return Err(invalid(
            "the first buffer is an external file, so the animation cannot be appended".into(),
        ));
    }

    let (arkit_frames, _) = motion.remap(&ARKIT_NAMES);
    let driven = driven_meshes(&root);
    if driven.is_empty() {
        return Err(invalid(
            "the avatar has no morph targets (blendshapes), so there is nothing to animate".into(),
        ));
    }
    let mut reports = Vec::new();
    let mut channels = Vec::new();
    let mut samplers = Vec::new();
    let times: Vec<f32> = (0..arkit_frames.len())
        .map(|t| t as f32 / motion.fps)
        .collect();
    let mut time_accessor = None;
    for (mesh_index, names, nodes) in driven {
        let retarget = Retarget::new(&names);
        let matched = retarget.source.iter().any(Option::is_some);
        reports.push(MeshReport {
            mesh: root["meshes"][mesh_index]["name"]
                .as_str()
                .map_or_else(|| format!("mesh {mesh_index}"), str::to_string),
            retarget: retarget.clone(),
        });
        if !matched || nodes.is_empty() {
            continue;
        }
        let input = match time_accessor {
            Some(a) => a,
            None => {
                let a = push_accessor(&mut root, &mut bin, &times, true)?;
                time_accessor = Some(a);
                a
            }
        };
        let weights: Vec<f32> = arkit_frames
            .iter()
            .flat_map(|f| retarget.apply(f))
            .collect();
        let output = push_accessor(&mut root, &mut bin, &weights, false)?;
        let sampler = samplers.len();
        samplers.push(json!({"input": input, "output": output, "interpolation": "LINEAR"}));
        for node in nodes {
            channels.push(json!({"sampler": sampler, "target": {"node": node, "path": "weights"}}));
        }
    }
    if channels.is_empty() {
        return Err(invalid(
            "no morph target of the avatar matches an ARKit blendshape name".into(),
        ));
    }
    array_mut(&mut root, "animations")?.push(json!({
        "name": "facetalk",
        "channels": channels,
        "samplers": samplers,
    }));
    let buffers = array_mut(&mut root, "buffers")?;
    if buffers.is_empty() {
        buffers.push(json!({}));
    }
    buffers[0]["byteLength"] = json!(bin.len());

    let json_bytes = serde_json::to_vec(&root).map_err(|e| invalid(e.to_string()))?;
    let out = pack_glb(json_bytes, bin).map_err(|e| invalid(e.to_string()))?;
    Ok((out, reports))
}

/// (mesh index, target names, nodes using the mesh) for every mesh with morph targets.
fn driven_meshes(root: &Value) -> Vec<(usize, Vec<String>, Vec<usize>)> {
    let empty = Vec::new();
    let meshes = root["meshes"].as_array().unwrap_or(&empty);
    let nodes = root["nodes"].as_array().unwrap_or(&empty);
    meshes
        .iter()
        .enumerate()
        .filter_map(|(i, mesh)| {
            let count = mesh["primitives"]
                .as_array()?
                .iter()
                .filter_map(|p| p["targets"].as_array().map(Vec::len))
                .max()?;
            if count == 0 {
                return None;
            }
            let names: Vec<String> = (0..count)
                .map(|t| {
                    mesh["extras"]["targetNames"][t]
                        .as_str()
                        .map_or_else(|| format!("target_{t}"), str::to_string)
                })
                .collect();
            let users = nodes
                .iter()
                .enumerate()
                .filter(|(_, n)| n["mesh"].as_u64() == Some(i as u64))
                .map(|(n, _)| n)
                .collect();
            Some((i, names, users))
        })
        .collect()
}

fn array_mut<'a>(root: &'a mut Value, key: &str) -> Result<&'a mut Vec<Value>, ExportError> {
    if root.get(key).is_none() {
        root[key] = json!([]);
    }
    root[key]
        .as_array_mut()
        .ok_or_else(|| ExportError::Invalid {
            path: Path::new(key).to_path_buf(),
            detail: format!("glTF `{key}` is not an array"),
        })
}

/// Appends `values` as a float SCALAR accessor (with min/max when `bounds`); returns its index.
fn push_accessor(
    root: &mut Value,
    bin: &mut Vec<u8>,
    values: &[f32],
    bounds: bool,
) -> Result<usize, ExportError> {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let offset = bin.len();
    bin.extend(values.iter().flat_map(|v| v.to_le_bytes()));
    let views = array_mut(root, "bufferViews")?;
    views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": values.len() * 4}));
    let view = views.len() - 1;
    let mut accessor = json!({
        "bufferView": view,
        "componentType": 5126,
        "count": values.len(),
        "type": "SCALAR",
    });
    if bounds {
        let min = values.iter().copied().fold(f32::INFINITY, f32::min);
        let max = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        accessor["min"] = json!([min]);
        accessor["max"] = json!([max]);
    }
    let accessors = array_mut(root, "accessors")?;
    accessors.push(accessor);
    Ok(accessors.len() - 1)
}
