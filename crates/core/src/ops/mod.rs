//! The numeric kernels the models run on, each with PyTorch semantics (and a parity test against
//! PyTorch fixtures in `crates/core/tests/parity.rs`).
//!
//! Sequence kernels follow PyTorch's layouts for batch 1: time-major `[T, C]` for linear layers,
//! normalisation over features and attention; channel-major `[C, T]` for convolutions and the
//! normalisations that pool over time (group norm, instance norm).

pub mod activation;
pub mod attention;
pub mod conv;
pub mod fast_math;
pub mod interpolate;
pub mod invariant_linear;
pub mod matmul;
mod matvec;
pub mod multiply_adds;
pub mod norm;

pub use activation::{Activation, gelu_erf, gelu_tanh, softmax_last_dim};
pub use attention::scaled_dot_product_attention;
pub use conv::{Conv1d, PaddingMode, conv1d};
/// The half-precision float of [`InvariantLinear::from_f16`] (the `half` crate's, re-exported so
/// that callers need not depend on it).
pub use half::f16;
pub use interpolate::linear_interpolate_time;
pub use invariant_linear::{InvariantLinear, WeightStorage};
pub use matmul::{linear, matmul, matmul_transposed};
pub use multiply_adds::multiply_adds;
pub use norm::{group_norm, instance_norm_time, layer_norm};
