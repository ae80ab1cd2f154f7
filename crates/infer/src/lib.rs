//! # facetalk-infer
//!
//! Speech-driven face animation in pure Rust, and the `facetalk` command-line tool.
//!
//! - [`assets`]: the default head every install carries;
//! - [`audio`]: audio files decoded to 16 kHz mono.

pub mod assets;
pub mod audio;
