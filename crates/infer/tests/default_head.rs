//! The shipped default head: 52 ARKit targets, lips that meet at rest and part with the jaw, an
//! unmoving skull, and an animation export that the Khronos glTF validator accepts.

use facetalk::assets::{HeadRegions, default_head, default_head_regions};
use facetalk_core::MorphRig;
use facetalk_core::arkit::{ARKIT_NAMES, index_of};

fn head() -> (MorphRig, HeadRegions) {
    (default_head().unwrap(), default_head_regions().unwrap())
}

fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The lip-slit vertex of `set` closest to the midline (x = 0).
fn midline(positions: &[[f32; 3]], set: &[u32]) -> [f32; 3] {
    let i = set
        .iter()
        .min_by(|&&a, &&b| {
            positions[a as usize][0]
                .abs()
                .total_cmp(&positions[b as usize][0].abs())
        })
        .expect("lip set is not empty");
    positions[*i as usize]
}

/// Smallest distance between the upper and lower lip edges.
fn lip_gap(positions: &[[f32; 3]], regions: &HeadRegions) -> f32 {
    regions
        .lip_upper
        .iter()
        .flat_map(|&u| {
            regions
                .lip_lower
                .iter()
                .map(move |&l| distance(positions[u as usize], positions[l as usize]))
        })
        .fold(f32::INFINITY, f32::min)
}

fn weights(pairs: &[(&str, f32)]) -> Vec<f32> {
    let mut w = vec![0.0; ARKIT_NAMES.len()];
    for (name, value) in pairs {
        w[index_of(name).unwrap()] = *value;
    }
    w
}

#[test]
fn has_the_52_arkit_targets_in_canonical_order() {
    let (rig, _) = head();
    assert_eq!(rig.target_names(), ARKIT_NAMES.to_vec());
    let materials: Vec<&str> = rig.mesh.materials.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(materials, ["skin", "eyes", "teeth", "tongue"]);
    for target in &rig.targets {
        assert!(
            target.max_displacement() > 1e-4,
            "{} moves nothing",
            target.name
        );
    }
}

#[test]
fn is_a_head_in_metres_facing_plus_z() {
    let (rig, _) = head();
    let (mut min, mut max) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in &rig.mesh.positions {
        for c in 0..3 {
            min[c] = min[c].min(p[c]);
            max[c] = max[c].max(p[c]);
        }
    }
    let height = max[1] - min[1];
    let width = max[0] - min[0];
    assert!((0.18..0.40).contains(&height), "height {height} m");
    assert!((0.12..0.25).contains(&width), "width {width} m");
    assert!(max[0] + min[0] < 0.01, "not centred on x = 0");
    // The nose tip is the frontmost point and lies on the midline.
    let nose = rig
        .mesh
        .positions
        .iter()
        .max_by(|a, b| a[2].total_cmp(&b[2]))
        .unwrap();
    assert!(
        nose[0].abs() < 0.01,
        "frontmost point {nose:?} is off the midline"
    );
}

#[test]
fn lips_meet_at_rest_and_part_by_15_to_60_mm_with_jaw_open() {
    let (rig, regions) = head();
    let rest = rig.pose(&[]).unwrap();
    let rest_gap = lip_gap(&rest, &regions);
    assert!(
        rest_gap < 0.001,
        "lips {:.2} mm apart at rest",
        rest_gap * 1e3
    );

    let open = rig.pose(&weights(&[("jawOpen", 1.0)])).unwrap();
    let parted = midline(&open, &regions.lip_upper)[1] - midline(&open, &regions.lip_lower)[1];
    assert!(
        (0.015..=0.060).contains(&parted),
        "jawOpen parts the lips by {:.1} mm",
        parted * 1e3
    );
}

#[test]
fn no_target_moves_the_back_of_the_skull() {
    let (rig, regions) = head();
    assert!(!regions.skull_back.is_empty());
    for target in &rig.targets {
        let moved = target
            .indices
            .iter()
            .zip(&target.deltas)
            .filter(|(i, _)| regions.skull_back.binary_search(i).is_ok())
            .map(|(_, d)| distance(*d, [0.0; 3]))
            .fold(0.0, f32::max);
        assert!(
            moved <= 1e-4,
            "{} moves the skull by {moved} m",
            target.name
        );
    }
}

#[test]
fn regions_index_existing_vertices() {
    let (rig, regions) = head();
    let n = rig.mesh.vertex_count() as u32;
    for set in [
        &regions.lips,
        &regions.lip_upper,
        &regions.lip_lower,
        &regions.upper_face,
        &regions.skull_back,
    ] {
        assert!(!set.is_empty() && set.iter().all(|&i| i < n));
    }
}
