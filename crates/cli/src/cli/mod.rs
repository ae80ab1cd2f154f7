//! The subcommands of the `facetalk` binary: thin front ends over the `facetalk` library.

pub mod animate;
pub mod batch;
pub mod options;

/// A command line that cannot run as given: the process exits with code 2, as for the argument
/// errors that `clap` reports.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);
