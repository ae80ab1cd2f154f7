//! Per-phone articulatory targets as ARKit weights, and how strongly each phone holds each group of
//! channels (its dominance, see [`super::coarticulation`]).
//!
//! Targets are written by channel name; a name without `Left`/`Right` that is not itself an ARKit
//! name (`mouthStretch`) sets both sides. Channels fall into [`Group`]s that coarticulate
//! independently: a phone can hold the lips firmly and leave the jaw to its neighbours.
//!
//! Phonetic classes:
//!
//! - bilabials `P B M`: lips closed for real (`mouthClose`, `mouthPress*`, a little `mouthRoll*`),
//!   jaw nearly shut, with overwhelming, narrow dominance of lips and jaw. In these tables
//!   `mouthClose` is the *fraction of the jaw's opening that the lips seal* (1 = lips meet whatever
//!   the jaw does); [`super::animate_phones`] turns it into the ARKit weight `mouthClose × jawOpen`,
//!   because on ARKit rigs mouthClose above jawOpen pushes the lips through each other;
//! - labiodentals `F V`: lower lip tucked under the upper teeth (`mouthRollLower`, a little
//!   `mouthUpperUp`, no `mouthLowerDown`), small jaw, strong lip dominance;
//! - vowels: jaw by height (open `AA AE AO AW AY` ≈ 0.55–0.62, mid `AH EH OW OY EY` ≈ 0.3–0.45,
//!   high `IY IH UW UH` ≈ 0.12–0.2), rounded `UW UH OW AO OY` pucker/funnel with wide anticipatory
//!   rounding dominance, spread `IY IH EY EH AE` stretch and smile slightly; diphthongs `AY AW OY
//!   EY OW` move from a first to a second target;
//! - postalveolars `SH ZH CH JH`: protruded lips (funnel, pucker), teeth nearly closed;
//! - `W` rounds strongly, `R` slightly; `TH DH` show the tongue tip;
//! - `S Z T D N L K G NG HH Y R`: low jaw and lip dominance, so they take the neighbouring
//!   vowels' shape (coarticulation), pulling the jaw only slightly closed.

use facetalk_core::arkit::{ARKIT_COUNT, ARKIT_NAMES, index_of};

use super::phones::Phone;

/// A full set of ARKit weights in canonical order.
pub(crate) type Pose = [f32; ARKIT_COUNT];

/// Index of an ARKit channel named by a literal in this module.
///
/// # Panics
/// If `name` is not an ARKit name: a typo in the tables, caught by the unit tests.
pub(crate) fn channel(name: &str) -> usize {
    index_of(name).unwrap_or_else(|| panic!("`{name}` is not an ARKit blendshape"))
}

/// The channels of `name`: itself if it is an ARKit name, else its `Left` and `Right` variants.
pub(crate) fn channels(name: &str) -> Vec<usize> {
    match index_of(name) {
        Some(index) => vec![index],
        None => vec![
            channel(&format!("{name}Left")),
            channel(&format!("{name}Right")),
        ],
    }
}

/// A pose from `(name, weight)` pairs, every other channel 0.
pub(crate) fn pose(entries: &[(&str, f32)]) -> Pose {
    let mut pose = [0.0; ARKIT_COUNT];
    for &(name, weight) in entries {
        for index in channels(name) {
            pose[index] = weight;
        }
    }
    pose
}

/// Groups of channels that coarticulate independently.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Group {
    /// `jaw*`.
    Jaw = 0,
    /// Vertical lip shape and contacts: close, press, roll, lower-down, upper-up, shrug.
    Lips = 1,
    /// Rounding: pucker and funnel.
    Round = 2,
    /// Spreading: stretch, smile, dimple, frown and sideways mouth.
    Spread = 3,
    /// `tongueOut`.
    Tongue = 4,
}

/// Number of [`Group`]s.
pub(crate) const GROUPS: usize = 5;

/// The group of each channel; `None` for the upper face, cheeks and nose, which articulation leaves
/// alone.
pub(crate) fn channel_groups() -> [Option<Group>; ARKIT_COUNT] {
    let mut groups = [None; ARKIT_COUNT];
    for (index, name) in ARKIT_NAMES.iter().enumerate() {
        let group = if name.starts_with("jaw") {
            Some(Group::Jaw)
        } else if ["mouthFunnel", "mouthPucker"].contains(name) {
            Some(Group::Round)
        } else if [
            "mouthClose",
            "mouthPress",
            "mouthRoll",
            "mouthLowerDown",
            "mouthUpperUp",
            "mouthShrug",
        ]
        .iter()
        .any(|prefix| name.starts_with(prefix))
        {
            Some(Group::Lips)
        } else if name.starts_with("mouth") {
            Some(Group::Spread)
        } else if *name == "tongueOut" {
            Some(Group::Tongue)
        } else {
            None
        };
        groups[index] = group;
    }
    groups
}

/// A Cohen–Massaro dominance function for one group: `D(τ) = alpha · exp(−(τ / width)^power)`,
/// where `τ` is the distance in seconds from the phone's core, and `width` is `before` ahead of the
/// core (anticipation) and `after` behind it (carry-over). In Cohen and Massaro's notation
/// `θ = width^−power` and `c = power`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Dominance {
    /// Peak dominance, held over the core.
    pub alpha: f64,
    /// Width in seconds of the anticipatory side (before the core).
    pub before: f64,
    /// Width in seconds of the carry-over side (after the core).
    pub after: f64,
    /// Shape exponent: 1 is Cohen and Massaro's exponential; larger is flatter near the core and
    /// steeper further out.
    pub power: f64,
}

impl Dominance {
    const fn new(alpha: f64, before: f64, after: f64) -> Self {
        Self {
            alpha,
            before,
            after,
            power: 1.5,
        }
    }
}

/// How a phone articulates.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Articulation {
    /// Target at the start of the phone.
    pub first: Pose,
    /// Target at the end, for diphthongs.
    pub second: Option<Pose>,
    /// Dominance of each [`Group`].
    pub dominance: [Dominance; GROUPS],
    /// Time in seconds at each end of the phone outside its core; the core, where the dominance is
    /// at its peak, is the rest (at least the midpoint).
    pub margin: f64,
    /// Whether the jaw and lip dominance are a contact (bilabial or labiodental) that style and
    /// coarticulation width must not weaken.
    pub contact: bool,
}

/// Dominance of lips and jaw at a bilabial closure: over 40 times any vowel's, so that at the
/// closure the blend is within a few percent of the closed target whatever the neighbours.
pub(crate) const BILABIAL_ALPHA: f64 = 40.0;

/// Dominance profile of a phone class, by group (jaw, lips, round, spread, tongue).
fn class_dominance(phone: Phone, silence_longness: f64) -> ([Dominance; GROUPS], f64, bool) {
    use Phone::*;
    let d = Dominance::new;
    let vowel_round = if matches!(phone, Uw | Uh | Ow | Ao | Oy | Aw | Er) {
        // Rounding is anticipated over several consonants (≈ 150 ms and more), carried over less.
        d(1.2, 0.16, 0.09)
    } else {
        d(0.8, 0.06, 0.06)
    };
    let transparent = |jaw: f64, lips: f64| {
        [
            d(jaw, 0.05, 0.05),
            d(lips, 0.04, 0.04),
            d(0.1, 0.05, 0.05),
            d(0.2, 0.05, 0.05),
            d(0.2, 0.04, 0.04),
        ]
    };
    match phone {
        Aa | Ae | Ah | Ao | Aw | Ay | Eh | Er | Ey | Ih | Iy | Ow | Oy | Uh | Uw => (
            [
                d(1.0, 0.07, 0.07),
                d(1.0, 0.06, 0.06),
                vowel_round,
                d(1.0, 0.07, 0.06),
                d(0.3, 0.05, 0.05),
            ],
            0.035,
            false,
        ),
        // Exponential (c = 1) and narrow: despite the huge α the lips part about 10 ms after the
        // segment ends (the core stops 35 ms short of them) over ≈ 45 ms, and the exponential's
        // heavier tail keeps that transition smooth; the jaw is slower than the lips.
        P | B | M => (
            [
                Dominance {
                    power: 1.0,
                    ..d(BILABIAL_ALPHA, 0.016, 0.016)
                },
                Dominance {
                    power: 1.0,
                    ..d(BILABIAL_ALPHA, 0.01, 0.01)
                },
                d(0.1, 0.05, 0.05),
                d(0.2, 0.04, 0.04),
                d(0.2, 0.04, 0.04),
            ],
            0.035,
            true,
        ),
        F | V => (
            [
                d(6.0, 0.03, 0.03),
                d(12.0, 0.025, 0.025),
                d(0.15, 0.05, 0.05),
                d(0.2, 0.04, 0.04),
                d(0.2, 0.04, 0.04),
            ],
            0.02,
            true,
        ),
        Sh | Zh | Ch | Jh => (
            [
                d(1.5, 0.04, 0.04),
                d(1.0, 0.04, 0.04),
                d(2.0, 0.06, 0.05),
                d(0.5, 0.04, 0.04),
                d(0.2, 0.04, 0.04),
            ],
            0.02,
            false,
        ),
        Th | Dh => {
            let mut profile = transparent(0.4, 0.3);
            profile[Group::Tongue as usize] = d(4.0, 0.03, 0.03);
            (profile, 0.015, false)
        }
        W => (
            [
                d(0.8, 0.05, 0.05),
                d(0.6, 0.05, 0.05),
                d(3.0, 0.09, 0.07),
                d(1.0, 0.06, 0.05),
                d(0.2, 0.04, 0.04),
            ],
            0.02,
            false,
        ),
        R => {
            let mut profile = transparent(0.3, 0.4);
            profile[Group::Round as usize] = d(0.7, 0.06, 0.05);
            (profile, 0.02, false)
        }
        Y => {
            let mut profile = transparent(0.3, 0.2);
            profile[Group::Spread as usize] = d(0.5, 0.05, 0.05);
            (profile, 0.02, false)
        }
        S | Z => (transparent(0.5, 0.2), 0.02, false),
        T | D | N | L => (transparent(0.35, 0.2), 0.015, false),
        K | G | Ng => (transparent(0.25, 0.15), 0.015, false),
        Hh => ([d(0.05, 0.04, 0.04); GROUPS], 0.015, false),
        Spn => ([d(0.5, 0.06, 0.06); GROUPS], 0.03, false),
        Sil => silence(silence_longness),
    }
}

/// Dominance of a silence whose "longness" is `long` (0 for a short pause between words, 1 for a
/// pause of 200 ms or more, or silence at the start or end): a long pause dominates and closes the
/// mouth, a short one only pulls the neighbours partly closed.
fn silence(long: f64) -> ([Dominance; GROUPS], f64, bool) {
    let alpha = 0.5 + long;
    // Closing after speech (the carry-over of the preceding phone is `before` this pause's core)
    // takes a little longer than opening before speech.
    ([Dominance::new(alpha, 0.08, 0.07); GROUPS], 0.04, false)
}

/// The target pose(s) of a phone.
fn targets(phone: Phone, silence_longness: f64) -> (Pose, Option<Pose>) {
    use Phone::*;
    let one = |entries: &[(&str, f32)]| (pose(entries), None);
    let two = |a: &[(&str, f32)], b: &[(&str, f32)]| (pose(a), Some(pose(b)));
    let open = [
        ("jawOpen", 0.6),
        ("mouthLowerDown", 0.18),
        ("mouthUpperUp", 0.05),
    ];
    let high_front = [
        ("jawOpen", 0.14),
        ("mouthStretch", 0.32),
        ("mouthSmile", 0.12),
    ];
    match phone {
        Aa => one(&[
            ("jawOpen", 0.62),
            ("mouthLowerDown", 0.2),
            ("mouthUpperUp", 0.05),
            ("mouthStretch", 0.05),
        ]),
        Ae => one(&[
            ("jawOpen", 0.55),
            ("mouthLowerDown", 0.25),
            ("mouthUpperUp", 0.15),
            ("mouthStretch", 0.3),
            ("mouthSmile", 0.1),
        ]),
        Ah => one(&[
            ("jawOpen", 0.38),
            ("mouthLowerDown", 0.12),
            ("mouthUpperUp", 0.05),
        ]),
        Ao => one(&[
            ("jawOpen", 0.55),
            ("mouthLowerDown", 0.1),
            ("mouthFunnel", 0.4),
            ("mouthPucker", 0.15),
        ]),
        Aw => two(
            &open,
            &[
                ("jawOpen", 0.18),
                ("mouthPucker", 0.5),
                ("mouthFunnel", 0.3),
            ],
        ),
        Ay => two(&open, &high_front),
        Eh => one(&[
            ("jawOpen", 0.35),
            ("mouthLowerDown", 0.12),
            ("mouthUpperUp", 0.08),
            ("mouthStretch", 0.25),
            ("mouthSmile", 0.05),
        ]),
        Er => one(&[
            ("jawOpen", 0.25),
            ("mouthUpperUp", 0.05),
            ("mouthFunnel", 0.25),
            ("mouthPucker", 0.2),
        ]),
        Ey => two(
            &[
                ("jawOpen", 0.32),
                ("mouthLowerDown", 0.08),
                ("mouthStretch", 0.25),
                ("mouthSmile", 0.06),
            ],
            &high_front,
        ),
        Ih => one(&[
            ("jawOpen", 0.18),
            ("mouthLowerDown", 0.05),
            ("mouthStretch", 0.28),
            ("mouthSmile", 0.08),
        ]),
        Iy => one(&[
            ("jawOpen", 0.12),
            ("mouthUpperUp", 0.05),
            ("mouthStretch", 0.38),
            ("mouthSmile", 0.18),
        ]),
        Ow => two(
            &[
                ("jawOpen", 0.38),
                ("mouthFunnel", 0.5),
                ("mouthPucker", 0.25),
            ],
            &[
                ("jawOpen", 0.18),
                ("mouthFunnel", 0.3),
                ("mouthPucker", 0.6),
            ],
        ),
        Oy => two(
            &[
                ("jawOpen", 0.45),
                ("mouthFunnel", 0.45),
                ("mouthPucker", 0.3),
            ],
            &high_front,
        ),
        Uh => one(&[
            ("jawOpen", 0.2),
            ("mouthFunnel", 0.3),
            ("mouthPucker", 0.45),
        ]),
        Uw => one(&[
            ("jawOpen", 0.12),
            ("mouthFunnel", 0.35),
            ("mouthPucker", 0.75),
        ]),
        P | B => one(&[
            ("jawOpen", 0.03),
            ("mouthClose", 1.0),
            ("mouthPress", 0.35),
            ("mouthRollLower", 0.08),
            ("mouthRollUpper", 0.06),
        ]),
        M => one(&[
            ("jawOpen", 0.03),
            ("mouthClose", 1.0),
            ("mouthPress", 0.25),
            ("mouthRollLower", 0.06),
            ("mouthRollUpper", 0.05),
        ]),
        F | V => one(&[
            ("jawOpen", 0.06),
            ("mouthRollLower", 0.55),
            ("mouthUpperUp", 0.2),
        ]),
        Sh | Zh | Ch | Jh => one(&[
            ("jawOpen", 0.05),
            ("mouthFunnel", 0.35),
            ("mouthPucker", 0.3),
            ("mouthUpperUp", 0.15),
            ("mouthLowerDown", 0.1),
        ]),
        Th | Dh => one(&[
            ("jawOpen", 0.1),
            ("mouthLowerDown", 0.08),
            ("tongueOut", 0.3),
        ]),
        S | Z => one(&[
            ("jawOpen", 0.04),
            ("mouthStretch", 0.12),
            ("mouthUpperUp", 0.05),
        ]),
        T | D | N => one(&[("jawOpen", 0.08)]),
        L => one(&[("jawOpen", 0.15)]),
        K | G | Ng => one(&[("jawOpen", 0.12)]),
        Hh => one(&[("jawOpen", 0.2)]),
        R => one(&[("jawOpen", 0.1), ("mouthPucker", 0.3), ("mouthFunnel", 0.2)]),
        W => one(&[
            ("jawOpen", 0.06),
            ("mouthPucker", 0.8),
            ("mouthFunnel", 0.35),
        ]),
        Y => one(&[
            ("jawOpen", 0.08),
            ("mouthStretch", 0.2),
            ("mouthSmile", 0.1),
        ]),
        Spn => one(&[("jawOpen", 0.2), ("mouthLowerDown", 0.08)]),
        // A short pause leaves the jaw a little open; a long one closes it.
        Sil => one(&[("jawOpen", (0.05 * (1.0 - silence_longness)) as f32)]),
    }
}

/// How `phone` articulates. Silence is given for a pause of the given longness (0 short … 1 long,
/// see [`super::coarticulation`]); other phones ignore it.
pub(crate) fn articulation(phone: Phone, silence_longness: f64) -> Articulation {
    let (first, second) = targets(phone, silence_longness);
    let (dominance, margin, contact) = class_dominance(phone, silence_longness);
    Articulation {
        first,
        second,
        dominance,
        margin,
        contact,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_phone_has_sane_targets_and_dominance() {
        for phone in Phone::ALL {
            let a = articulation(phone, 0.5);
            for pose in std::iter::once(&a.first).chain(a.second.as_ref()) {
                assert!(pose.iter().all(|w| (0.0..=1.0).contains(w)), "{phone}");
            }
            for d in a.dominance {
                assert!(d.alpha > 0.0 && d.before > 0.0 && d.after > 0.0, "{phone}");
            }
            assert!(a.margin > 0.0);
        }
    }

    #[test]
    fn groups_cover_the_mouth_only() {
        let groups = channel_groups();
        let group = |name| groups[channel(name)];
        assert_eq!(group("jawOpen"), Some(Group::Jaw));
        assert_eq!(group("mouthClose"), Some(Group::Lips));
        assert_eq!(group("mouthPressLeft"), Some(Group::Lips));
        assert_eq!(group("mouthPucker"), Some(Group::Round));
        assert_eq!(group("mouthSmileRight"), Some(Group::Spread));
        assert_eq!(group("tongueOut"), Some(Group::Tongue));
        assert_eq!(group("eyeBlinkLeft"), None);
        assert_eq!(group("browInnerUp"), None);
        assert_eq!(group("cheekPuff"), None);
        assert_eq!(channels("mouthStretch").len(), 2);
        assert_eq!(channels("jawOpen"), vec![17]);
    }

    #[test]
    fn phonetic_classes() {
        let w = |phone, name| articulation(phone, 1.0).first[channel(name)];
        for p in [Phone::P, Phone::B, Phone::M] {
            assert!(w(p, "mouthClose") == 1.0 && w(p, "jawOpen") <= 0.05);
            assert!(articulation(p, 1.0).contact);
        }
        assert!(w(Phone::F, "mouthRollLower") > 0.4 && w(Phone::V, "mouthLowerDownLeft") == 0.0);
        assert!(w(Phone::Aa, "jawOpen") > w(Phone::Eh, "jawOpen"));
        assert!(w(Phone::Eh, "jawOpen") > w(Phone::Iy, "jawOpen"));
        assert!(w(Phone::Uw, "mouthPucker") > w(Phone::Iy, "mouthPucker"));
        assert!(w(Phone::Iy, "mouthStretchLeft") > w(Phone::Uw, "mouthStretchLeft"));
        assert!(w(Phone::Th, "tongueOut") > 0.2);
        let ay = articulation(Phone::Ay, 1.0);
        let second = ay.second.unwrap();
        assert!(ay.first[channel("jawOpen")] > second[channel("jawOpen")]);
        // Short pauses leave the jaw a little open, long ones close it.
        assert!(articulation(Phone::Sil, 0.0).first[channel("jawOpen")] > 0.0);
        assert_eq!(articulation(Phone::Sil, 1.0).first, [0.0; ARKIT_COUNT]);
        let round = articulation(Phone::Uw, 1.0).dominance[Group::Round as usize];
        let spread = articulation(Phone::Iy, 1.0).dominance[Group::Round as usize];
        assert!(round.before > 2.0 * spread.before);
    }
}
