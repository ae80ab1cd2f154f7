//! The JSON motion format the player opens: a motion or an error; a motion that parses can be
//! sampled at any time and written back to the same motion.

use facetalk_core::{Motion, RigMotion};

/// Parses `data` (if UTF-8) as a motion, samples it, and writes it back.
pub fn check(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(motion) = Motion::from_json(text) else {
        return;
    };
    let names: Vec<&str> = motion.names.iter().map(String::as_str).collect();
    let sampled = RigMotion::for_targets(&motion, &names);
    let mut weights = Vec::new();
    for t in [-1.0, 0.0, 0.013, 1.5, 1e9, f64::NAN] {
        sampled.weights_at(t, &mut weights);
        let _ = sampled.frame_at(t);
    }
    let again = Motion::from_json(&motion.to_json()).expect("a written motion parses");
    assert_eq!(again, motion, "the motion survives writing and reading");
}
