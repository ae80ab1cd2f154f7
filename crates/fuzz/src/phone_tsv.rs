//! Phone-timing files (`start end phone` lines): segments or an error naming the line; timings
//! that parse drive the phone animator to a valid, finite motion (or its length error).

use std::path::Path;

use facetalk::{Driver, PhoneTimings, Prediction};

/// Longer timings are parsed but not animated here: animating is linear in the length, and the
/// animator's own length limit is tested in its crate.
const ANIMATE_AT_MOST_SECS: f64 = 60.0;

/// Parses `data` (if UTF-8) as phone timings and animates them.
pub fn check(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(phones) = PhoneTimings::parse(text, Path::new("phones.tsv")) else {
        return;
    };
    let end = phones.segments.last().map_or(0.0, |s| s.end_secs);
    if end > ANIMATE_AT_MOST_SECS {
        return;
    }
    if let Ok(prediction) = Driver::phones().animate(None, Some(&phones), &mut |_, _| {}) {
        let Prediction::Blendshapes(motion) = prediction else {
            panic!("the phone animator gives blendshapes");
        };
        motion.validate().expect("the animator's motion is valid");
    }
}
