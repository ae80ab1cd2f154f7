//! # facetalk-infer
//!
//! Inference for facetalk, speech in, talking 3D face out. So far:
//!
//! - [`animator`]: the phone-driven animator, which turns timed ARPAbet phones (and optional
//!   prosody) into ARKit-52 blendshape [`Motion`](facetalk_core::Motion) — a product feature for
//!   text-to-speech engines that report phones, and the teacher that generates training motion.

pub mod animator;

pub use animator::{
    AnimatorError, ParseError, Phone, PhoneSegment, Prosody, ProsodyError, Style, animate_phones,
    parse_phone_tsv,
};
