//! The phone-driven animator: timed ARPAbet phones (and optional prosody) in, 52 ARKit blendshape
//! weights per frame out.

mod articulation;
mod coarticulation;
mod phones;
mod prosody;
mod random;
mod style;

pub use phones::{
    OVERLAP_TOLERANCE_SECS, ParseError, ParseErrorKind, Phone, PhoneSegment, SegmentProblem,
    UnknownPhone, normalize_segments, parse_phone_tsv,
};
pub use prosody::{MAX_PITCH_HZ, MIN_PITCH_HZ, Prosody, ProsodyError};
pub use style::{STYLE_PRESETS, Style};
