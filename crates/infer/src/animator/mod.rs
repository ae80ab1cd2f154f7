//! The phone-driven animator: timed ARPAbet phones (and optional prosody) in, 52 ARKit blendshape
//! weights per frame out.

mod phones;

pub use phones::{
    OVERLAP_TOLERANCE_SECS, ParseError, ParseErrorKind, Phone, PhoneSegment, SegmentProblem,
    UnknownPhone, normalize_segments, parse_phone_tsv,
};
