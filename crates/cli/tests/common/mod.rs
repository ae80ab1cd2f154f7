//! Helpers shared by the CLI's integration tests (each test file is its own binary and uses
//! some of them, hence the `dead_code` allowance).
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// A path inside the repository.
pub fn repo(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(path)
}

/// A command for the `facetalk` binary that cargo built for these tests.
pub fn facetalk_command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_facetalk"))
}

/// Runs the `facetalk` binary with `args` and returns its status and output.
pub fn facetalk(args: &[&str]) -> Output {
    facetalk_command()
        .args(args)
        .output()
        .expect("the facetalk binary runs")
}
