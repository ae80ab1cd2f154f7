//! OBJ templates (a FLAME/VOCASET template, say): positions and triangles in file order.

use std::path::Path;

use super::ImportError;
use crate::mesh::{Material, Mesh};

/// Loads an OBJ file as a mesh whose vertices keep the file's `v` order, so per-vertex offsets (a
/// model's output) line up with them. Polygons are triangulated by `tobj`; UVs and materials are not
/// read; normals are computed. All objects and groups are merged into one submesh. Vertices with
/// bit-identical coordinates are treated as one by the faces that use them.
pub fn load_obj_mesh(path: impl AsRef<Path>) -> Result<Mesh, ImportError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        cause: source,
    })?;
    parse_obj_mesh(&text, path)
}

/// Parses the text of an OBJ file as [`load_obj_mesh`] does; `path` names it in errors.
pub fn parse_obj_mesh(text: &str, path: &Path) -> Result<Mesh, ImportError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // Materials are not read, so `mtllib` files are never opened.
    let geometry = positions_and_faces(text);
    let (models, _) = tobj::load_obj_buf(&mut geometry.as_bytes(), &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|source| ImportError::Obj {
        path: path.to_path_buf(),
        cause: source,
    })?;
    let positions = file_order_positions(text, path)?;
    // tobj renumbers each object's vertices by first use; map them back to the file's numbering
    // through their (bit-identical) coordinates, so offsets indexed in file order line up.
    let mut original_index = std::collections::HashMap::new();
    for (i, p) in positions.iter().enumerate().rev() {
        original_index.insert(p.map(f32::to_bits), i as u32);
    }
    let mut indices = Vec::new();
    for model in &models {
        let local: Vec<u32> = model
            .mesh
            .positions
            .chunks_exact(3)
            .map(|p| {
                original_index
                    .get(&[p[0].to_bits(), p[1].to_bits(), p[2].to_bits()])
                    .copied()
                    .ok_or_else(|| {
                        ImportError::invalid(path, "a face vertex is not among the `v` lines")
                    })
            })
            .collect::<Result<_, _>>()?;
        for &i in &model.mesh.indices {
            let v = local
                .get(i as usize)
                .ok_or_else(|| ImportError::invalid(path, "a face refers to a missing vertex"))?;
            indices.push(*v);
        }
    }
    if indices.is_empty() {
        return Err(ImportError::invalid(
            path,
            "the file has vertices but no faces",
        ));
    }
    Mesh::from_triangles(
        positions,
        indices,
        Material::new("skin", [0.8, 0.62, 0.52, 1.0], 0.6),
    )
    .map_err(|e| ImportError::invalid(path, e.0))
}

/// `text` with only what the import reads: no texture-coordinate or normal lines, and face
/// corners reduced to their vertex index (`f 1/2/3 …` → `f 1 …`). tobj 4 then never resolves
/// texture or normal indices, which it multiplies unchecked (an out-of-range one overflowed).
fn positions_and_faces(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut fields = line.split_whitespace();
        match fields.next() {
            Some("vt" | "vn" | "vp") => continue,
            Some("f") => {
                out.push('f');
                for corner in fields {
                    out.push(' ');
                    out.push_str(corner.split('/').next().unwrap_or(corner));
                }
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    out
}

/// The `v x y z` lines of an OBJ file, in file order.
fn file_order_positions(text: &str, path: &Path) -> Result<Vec<[f32; 3]>, ImportError> {
    let mut positions = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut fields = line.split_whitespace();
        if fields.next() != Some("v") {
            continue;
        }
        let mut p = [0.0f32; 3];
        for c in &mut p {
            *c = fields.next().and_then(|f| f.parse().ok()).ok_or_else(|| {
                ImportError::invalid(path, format!("line {}: bad vertex", line_no + 1))
            })?;
        }
        positions.push(p);
    }
    if positions.is_empty() {
        return Err(ImportError::invalid(path, "the file contains no vertices"));
    }
    Ok(positions)
}
