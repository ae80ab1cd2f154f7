//! The phone-driven animator: timed ARPAbet phones (and optional prosody) in, 52 ARKit blendshape
//! weights per frame out.
//!
//! The mouth is Cohen–Massaro coarticulation (module `coarticulation`) of per-phone articulatory
//! targets (module `articulation`); the [`Style`] and, when given, the loudness scale the
//! articulation; the upper face (module `upper_face`) adds blinks, brow accents and saccades. The
//! same inputs and seed always give the same motion (module `random` says why the generator is
//! PCG64).
//!
//! Frames: frame `k` is time `k / fps`, and there are `ceil(end · fps) + 1` frames, where `end` is
//! the last segment's end, so the last frame is at or just after it (one neutral frame for no
//! segments).

mod articulation;
mod coarticulation;
mod phones;
mod prosody;
mod random;
mod style;
mod upper_face;

use facetalk_core::Motion;
use facetalk_core::arkit::{ARKIT_COUNT, ARKIT_NAMES};
use thiserror::Error;

pub use phones::{
    OVERLAP_TOLERANCE_SECS, ParseError, ParseErrorKind, Phone, PhoneSegment, SegmentProblem,
    UnknownPhone, normalize_segments, parse_phone_tsv,
};
pub use prosody::{MAX_PITCH_HZ, MIN_PITCH_HZ, Prosody, ProsodyError};
pub use style::{STYLE_PRESETS, Style};

use articulation::{Pose, channel, channels};
use coarticulation::Coarticulator;
use random::{Random, Stream};
use upper_face::UpperFace;

/// Highest accepted frame rate.
pub const MAX_FPS: f32 = 1000.0;
/// Most frames one call produces (over 18 hours at 30 fps).
pub const MAX_FRAMES: usize = 2_000_000;

/// Why phones could not be animated.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum AnimatorError {
    /// A frame rate that is not in (0, [`MAX_FPS`]].
    #[error("fps must be positive, finite and at most {MAX_FPS}, got {0}")]
    Fps(f32),
    /// A style parameter outside its range (see [`Style::validate`]).
    #[error("style parameter `{field}` is out of range: {value}")]
    Style {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f32,
    },
    /// Phone segments that are not a time-ordered alignment.
    #[error("phone segment {index}: {problem}")]
    Segment {
        /// Index of the offending segment.
        index: usize,
        /// What is wrong.
        problem: SegmentProblem,
    },
    /// Invalid prosody.
    #[error(transparent)]
    Prosody(#[from] ProsodyError),
    /// More than [`MAX_FRAMES`] frames.
    #[error("{frames} frames is more than the {MAX_FRAMES} one call may produce")]
    TooLong {
        /// The frame count the input asks for.
        frames: f64,
    },
}

/// Range of the gain that style and loudness apply to the articulation.
const GAIN_RANGE: (f32, f32) = (0.3, 1.8);

/// Per-frame shaping of the blended mouth by style and loudness.
struct Shaping {
    /// `jawOpen`, scaled with the jaw gain.
    jaw: usize,
    /// `mouthClose`, blended as a lip-seal fraction and then applied against the jaw.
    close: usize,
    /// Channels that part the lips (funnel, lower lip down, upper lip up), which yield to a seal.
    parting: Vec<usize>,
    /// Lip-shape channels scaled with the lip gain (contacts — close, press, roll — are not).
    lips: Vec<usize>,
    /// The smile channels, which get the style's smile bias.
    smile: Vec<usize>,
    /// Funnel and pucker, which the smile bias yields to.
    rounding: [usize; 2],
    /// Left channels of the mouth, for the asymmetry.
    left: Vec<usize>,
    /// The matching right channels.
    right: Vec<usize>,
}

impl Shaping {
    fn new() -> Self {
        let pairs = [
            "mouthSmile",
            "mouthStretch",
            "mouthPress",
            "mouthLowerDown",
            "mouthUpperUp",
            "mouthDimple",
            "mouthFrown",
        ];
        Self {
            jaw: channel("jawOpen"),
            close: channel("mouthClose"),
            parting: ["mouthLowerDown", "mouthUpperUp"]
                .iter()
                .flat_map(|name| channels(name))
                .chain([channel("mouthFunnel")])
                .collect(),
            lips: [
                "mouthLowerDown",
                "mouthUpperUp",
                "mouthStretch",
                "mouthSmile",
            ]
            .iter()
            .flat_map(|name| channels(name))
            .chain([channel("mouthFunnel"), channel("mouthPucker")])
            .collect(),
            smile: channels("mouthSmile"),
            rounding: [channel("mouthFunnel"), channel("mouthPucker")],
            left: pairs.iter().map(|p| channel(&format!("{p}Left"))).collect(),
            right: pairs
                .iter()
                .map(|p| channel(&format!("{p}Right")))
                .collect(),
        }
    }
}

/// Animates timed phones into ARKit-52 motion at `fps`.
///
/// `phones` must be time-ordered (see [`normalize_segments`] for what is tolerated); gaps are
/// silence. `prosody`, if given, modulates the articulation by loudness and places brow accents on
/// pitch and loudness peaks (otherwise accents fall on primary-stressed vowels). Weights are in
/// [0, 1] and finite; the result is the same for the same inputs and `seed`.
pub fn animate_phones(
    phones: &[PhoneSegment],
    prosody: Option<&Prosody>,
    style: &Style,
    fps: f32,
    seed: u64,
) -> Result<Motion, AnimatorError> {
    if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
        return Err(AnimatorError::Fps(fps));
    }
    style
        .validate()
        .map_err(|(field, value)| AnimatorError::Style { field, value })?;
    if let Some(prosody) = prosody {
        prosody.validate()?;
    }
    let mut segments = phones.to_vec();
    normalize_segments(&mut segments)
        .map_err(|(index, problem)| AnimatorError::Segment { index, problem })?;

    let end = segments.last().map_or(0.0, |s| s.end_secs);
    let fps64 = f64::from(fps);
    let frame_count = (end * fps64 - 1e-9).ceil().max(0.0) + 1.0;
    if frame_count > MAX_FRAMES as f64 {
        return Err(AnimatorError::TooLong {
            frames: frame_count,
        });
    }
    let frame_count = frame_count as usize;
    let duration = (frame_count - 1) as f64 / fps64;

    let mouth = Coarticulator::new(&segments, f64::from(style.coarticulation), fps64);
    let upper = UpperFace::plan(&segments, prosody, style, duration, seed);
    let shaping = Shaping::new();
    let side = Random::new(seed, Stream::Asymmetry).sign() as f32;
    let jaw_gain = style.articulation * (1.0 + 0.35 * style.jaw_balance);
    let lip_gain = style.articulation * (1.0 - 0.35 * style.jaw_balance);

    let frames = (0..frame_count)
        .map(|k| {
            let t = k as f64 / fps64;
            // Louder → wider, about the utterance's middle loudness.
            let loud = prosody
                .and_then(|p| p.loudness_at(t))
                .map_or(1.0, |l| 1.0 + style.loudness * (l - 0.5));
            let gain = |g: f32| (g * loud).clamp(GAIN_RANGE.0, GAIN_RANGE.1);
            let mut gains: Pose = [1.0; ARKIT_COUNT];
            gains[shaping.jaw] = gain(jaw_gain);
            for &i in &shaping.lips {
                gains[i] = gain(lip_gain);
            }
            let (mut pose, speaking) = mouth.evaluate(t, &gains);
            // The smile bias holds while speaking (not in pauses, which relax) and yields to rounding.
            let rounding = pose[shaping.rounding[0]].max(pose[shaping.rounding[1]]);
            for &i in &shaping.smile {
                pose[i] += style.smile * speaking * (1.0 - rounding).max(0.0);
            }
            let lean = 0.5 * style.asymmetry * side;
            for (&l, &r) in shaping.left.iter().zip(&shaping.right) {
                pose[l] *= 1.0 + lean;
                pose[r] *= 1.0 - lean;
            }
            // On ARKit rigs mouthClose closes the lips *against an open jaw*: at mouthClose =
            // jawOpen the lips meet, above it they pass through each other. It is blended as the
            // fraction of the jaw's opening the lips seal (1 at a bilabial) and applied here.
            // Lips cannot be sealed and parted at once: at a seal the channels that part them
            // (funnel, lip raisers) give way, so anticipatory rounding at a bilabial is a pucker.
            let seal = pose[shaping.close].clamp(0.0, 1.0);
            for &i in &shaping.parting {
                pose[i] *= 1.0 - seal;
            }
            pose[shaping.close] = seal * pose[shaping.jaw].clamp(0.0, 1.0);
            upper.apply(t, &mut pose);
            pose.iter()
                .map(|&w| {
                    if w.is_finite() {
                        w.clamp(0.0, 1.0)
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    Ok(Motion {
        fps,
        names: ARKIT_NAMES.iter().map(|n| n.to_string()).collect(),
        frames,
    })
}
