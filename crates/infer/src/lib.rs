//! # facetalk-infer
//!
//! Inference for facetalk, speech in, talking 3D face out. So far:
//!
//! - [`animator`]: the phone-driven animator (in progress): timed ARPAbet phones.

pub mod animator;

pub use animator::{ParseError, Phone, PhoneSegment, parse_phone_tsv};
