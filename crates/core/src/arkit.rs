//! The 52 ARKit blendshape names, in Apple's camelCase and in the PascalCase that Live Link Face and
//! NVIDIA tools use, with look-up by either spelling.
//!
//! Datasets and rigs disagree on the order of these channels: always map by name, never by position.

/// Number of ARKit blendshapes.
pub const ARKIT_COUNT: usize = 52;

/// The 52 ARKit blendshape names (camelCase, as `ARFaceAnchor.BlendShapeLocation` spells them), in the
/// canonical order facetalk uses for its motion format and its models.
pub const ARKIT_NAMES: [&str; ARKIT_COUNT] = [
    "eyeBlinkLeft",
    "eyeLookDownLeft",
    "eyeLookInLeft",
    "eyeLookOutLeft",
    "eyeLookUpLeft",
    "eyeSquintLeft",
    "eyeWideLeft",
    "eyeBlinkRight",
    "eyeLookDownRight",
    "eyeLookInRight",
    "eyeLookOutRight",
    "eyeLookUpRight",
    "eyeSquintRight",
    "eyeWideRight",
    "jawForward",
    "jawLeft",
    "jawRight",
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthLeft",
    "mouthRight",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthRollLower",
    "mouthRollUpper",
    "mouthShrugLower",
    "mouthShrugUpper",
    "mouthPressLeft",
    "mouthPressRight",
    "mouthLowerDownLeft",
    "mouthLowerDownRight",
    "mouthUpperUpLeft",
    "mouthUpperUpRight",
    "browDownLeft",
    "browDownRight",
    "browInnerUp",
    "browOuterUpLeft",
    "browOuterUpRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
    "tongueOut",
];

/// The PascalCase spelling of an ARKit name (`jawOpen` → `JawOpen`), as Live Link Face writes it.
pub fn pascal_case(name: &str) -> String {
    let mut chars = name.chars();
    match chars.next() {
        Some(first) => first.to_ascii_uppercase().to_string() + chars.as_str(),
        None => String::new(),
    }
}

/// Index of a blendshape in [`ARKIT_NAMES`], accepting camelCase, PascalCase or any other letter case.
pub fn index_of(name: &str) -> Option<usize> {
    ARKIT_NAMES
        .iter()
        .position(|candidate| candidate.eq_ignore_ascii_case(name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_52() {
        let mut sorted = ARKIT_NAMES.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), ARKIT_COUNT);
    }

    #[test]
    fn lookup_accepts_both_spellings() {
        assert_eq!(index_of("jawOpen"), Some(17));
        assert_eq!(index_of("JawOpen"), Some(17));
        assert_eq!(index_of("JAWOPEN"), Some(17));
        assert_eq!(index_of("jaw_open"), None);
        assert_eq!(pascal_case("mouthSmileLeft"), "MouthSmileLeft");
        for (i, name) in ARKIT_NAMES.iter().enumerate() {
            assert_eq!(index_of(&pascal_case(name)), Some(i));
        }
    }
}
