//! # facetalk-infer
//!
//! Speech-driven face animation in pure Rust, and the `facetalk` command-line tool.
//!
//! - [`assets`]: the default head every install carries.

pub mod assets;
