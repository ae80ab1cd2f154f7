//! # facetalk-infer
//!
//! Speech-driven face animation in pure Rust, and the `facetalk` command-line tool.
//!
//! - [`assets`]: the default head every install carries.
//! - [`models`]: pure-Rust ports of FaceFormer and CodeTalker, run from their converted official
//!   checkpoints.

pub mod assets;
pub mod models;
