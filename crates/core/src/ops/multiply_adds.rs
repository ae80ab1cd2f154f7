//! A running count of the multiply-adds the dense kernels perform: matrix products (and the
//! convolutions and attention built on them), matrix-vector products and [`InvariantLinear`]'s
//! products. Benchmarks read it around a run to set the run against its arithmetic floor (the
//! count at the CPU's fused multiply-add peak). Counting is one relaxed atomic add per product.
//!
//! [`InvariantLinear`]: super::InvariantLinear

use std::sync::atomic::{AtomicU64, Ordering};

static COUNT: AtomicU64 = AtomicU64::new(0);

/// Multiply-adds performed by this process's dense kernels so far (all threads).
pub fn multiply_adds() -> u64 {
    COUNT.load(Ordering::Relaxed)
}

/// Counts a product of `m × k` by `k × n`.
pub(crate) fn count_product(m: usize, n: usize, k: usize) {
    let macs = (m as u64).saturating_mul(n as u64).saturating_mul(k as u64);
    COUNT.fetch_add(macs, Ordering::Relaxed);
}
