//! The subcommands of the `facetalk` binary.

pub mod outputs;
pub mod peer_driven;
pub mod phone_driven;
