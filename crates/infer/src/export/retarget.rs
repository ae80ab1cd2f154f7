//! Matching a rig's morph-target names to ARKit blendshapes, so facetalk drives avatars whose
//! targets are spelt `jawOpen`, `JawOpen`, `jaw_open`, `blendShape1.jawOpen`, `EyeBlink_L`, ….

use facetalk_core::arkit::{ARKIT_NAMES, index_of};

/// The ARKit index a morph-target name refers to, if any.
///
/// Rules, in order: anything up to the last `.` or `:` is a namespace and dropped; a last token
/// `L`/`Left` or `R`/`Right` (after `_`, `-`, ` ` or `.`) is the side; separators are removed; the
/// rest is compared with the ARKit names ignoring case; a leading `ARKit`, `BS` or `blendShape`
/// prefix is tried without.
pub fn arkit_index(target_name: &str) -> Option<usize> {
    let base = target_name.rsplit(['.', ':']).next().unwrap_or(target_name);
    let tokens: Vec<&str> = base
        .split(['_', '-', ' '])
        .filter(|t| !t.is_empty())
        .collect();
    let (stem, side) = match tokens.split_last() {
        Some((last, rest)) if !rest.is_empty() => match last.to_ascii_lowercase().as_str() {
            "l" | "left" => (rest.concat(), "Left"),
            "r" | "right" => (rest.concat(), "Right"),
            _ => (tokens.concat(), ""),
        },
        _ => (tokens.concat(), ""),
    };
    let candidate = format!("{stem}{side}");
    if let Some(i) = index_of(&candidate) {
        return Some(i);
    }
    let lower = candidate.to_ascii_lowercase();
    ["arkit", "blendshape", "bs"]
        .iter()
        .find_map(|prefix| lower.strip_prefix(prefix).and_then(index_of))
}

/// How a rig's targets map onto ARKit.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Retarget {
    /// For each rig target, the ARKit index that drives it.
    pub source: Vec<Option<usize>>,
    /// Rig targets no ARKit blendshape drives.
    pub unmatched_targets: Vec<String>,
    /// ARKit blendshapes the rig has no target for.
    pub missing_arkit: Vec<&'static str>,
}

impl Retarget {
    /// Matches every target name; each ARKit blendshape drives every target that names it.
    pub fn new<S: AsRef<str>>(target_names: &[S]) -> Self {
        let source: Vec<Option<usize>> = target_names
            .iter()
            .map(|n| arkit_index(n.as_ref()))
            .collect();
        let unmatched_targets = target_names
            .iter()
            .zip(&source)
            .filter(|(_, s)| s.is_none())
            .map(|(n, _)| n.as_ref().to_string())
            .collect();
        let missing_arkit = ARKIT_NAMES
            .iter()
            .enumerate()
            .filter(|(i, _)| !source.contains(&Some(*i)))
            .map(|(_, n)| *n)
            .collect();
        Self {
            source,
            unmatched_targets,
            missing_arkit,
        }
    }

    /// The rig's weights for one frame of ARKit weights (canonical order); unmatched targets get 0.
    pub fn apply(&self, arkit_frame: &[f32]) -> Vec<f32> {
        self.source
            .iter()
            .map(|s| s.and_then(|i| arkit_frame.get(i).copied()).unwrap_or(0.0))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn common_spellings_match() {
        let jaw = index_of("jawOpen");
        for name in [
            "jawOpen",
            "JawOpen",
            "jaw_open",
            "blendShape1.jawOpen",
            "ARKit_JawOpen",
            "BS_jawOpen",
            "Face:jawOpen",
        ] {
            assert_eq!(arkit_index(name), jaw, "{name}");
        }
        let blink = index_of("eyeBlinkLeft");
        for name in [
            "eyeBlinkLeft",
            "EyeBlink_L",
            "eye_blink_left",
            "eyeBlink-L",
            "Eye Blink L",
        ] {
            assert_eq!(arkit_index(name), blink, "{name}");
        }
        for name in ["mouthOpen", "viseme_aa", "L", "", "smile"] {
            assert_eq!(arkit_index(name), None, "{name}");
        }
    }

    #[test]
    fn report_lists_what_did_not_match() {
        let r = Retarget::new(&["JawOpen", "extra", "mouthClose"]);
        assert_eq!(r.unmatched_targets, vec!["extra"]);
        assert_eq!(r.missing_arkit.len(), 50);
        let mut frame = vec![0.0; 52];
        frame[index_of("jawOpen").unwrap()] = 0.7;
        assert_eq!(r.apply(&frame), vec![0.7, 0.0, 0.0]);
    }
}
