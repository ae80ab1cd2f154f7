//! OBJ template text: a valid mesh in file order, or an error naming the problem.

use std::path::Path;

use facetalk_core::import::parse_obj_mesh;

/// Parses `data` (if UTF-8, as files are read) as an OBJ template.
pub fn check(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(mesh) = parse_obj_mesh(text, Path::new("template.obj")) {
        mesh.validate().expect("an imported mesh is valid");
    }
}
