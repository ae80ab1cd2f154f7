//! OBJ templates: vertices keep the file's order (so per-vertex offsets line up), polygons are
//! triangulated, bad files give errors naming the file.

use facetalk_core::import::load_obj_mesh;
use facetalk_core::morph::apply_vertex_offsets;

const TWO_OBJECTS: &str = "\
# two objects; the second uses vertices in reverse order of appearance
o first
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
f 1 2 3 4
o second
v 0 0 1
v 1 0 1
v 0 1 1
f 7/1 6/2 5/3
";

#[test]
fn keeps_file_vertex_order_and_triangulates() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("template.obj");
    std::fs::write(&path, TWO_OBJECTS).unwrap();
    let mesh = load_obj_mesh(&path).unwrap();
    assert_eq!(mesh.vertex_count(), 7);
    assert_eq!(mesh.positions[4], [0.0, 0.0, 1.0]);
    assert_eq!(mesh.positions[6], [0.0, 1.0, 1.0]);
    let triangles: Vec<[u32; 3]> = mesh.triangles().collect();
    assert_eq!(triangles.len(), 3);
    assert_eq!(triangles[2], [6, 5, 4]);
    assert!(mesh.normals.iter().all(|n| (n[2].abs() - 1.0).abs() < 1e-6));
    let offsets: Vec<f32> = (0..21).map(|i| i as f32).collect();
    let moved = apply_vertex_offsets(&mesh.positions, &offsets).unwrap();
    assert_eq!(moved[6], [18.0, 20.0, 21.0]);
}

#[test]
fn bad_files_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in [
        ("empty.obj", ""),
        ("no_faces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"),
        ("bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"),
        ("bad_number.obj", "v 0 zero 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let err = load_obj_mesh(&path).expect_err(name);
        assert!(err.to_string().contains(name), "{name}: {err}");
    }
    assert!(load_obj_mesh(dir.path().join("absent.obj")).is_err());
}
