//! `exp`, `erf` and `tanh` written so that the compiler vectorises them inside a caller's
//! element loop (AVX2 where the caller enables it, else SSE2), with the same operations, hence
//! the same bits, on every path. The libm functions they replace are scalar and branchy, and
//! were 6–8 % of the peers' run time in GELU alone.
//!
//! - `exp`: `2^k·p(r)` with `k = round(x/ln 2)`, `r = x − k·ln 2` (ln 2 in two parts) and the
//!   degree-7 Taylor polynomial on `|r| ≤ ln 2/2` (relative error below 2e-7); arguments are
//!   clamped to `[−87.3, 88.3]`, so `exp` of a very negative number is about 1e-38, not 0.
//! - `erf`: Abramowitz & Stegun 7.1.26 (absolute error ≤ 1.5e-7; below 5e-7 evaluated in `f32`),
//!   the approximation PyTorch's vectorised CPU GELU uses.
//! - `tanh`: `sign(x)·(1 − 2/(exp(2|x|) + 1))` (absolute error below 2.5e-7).

/// `1/ln 2`.
const LOG2E: f32 = std::f32::consts::LOG2_E;
/// `ln 2` split so that `k·LN2_HI` is exact for the `k` of `f32` arguments.
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
/// `1.5·2^23`: adding and subtracting it rounds to the nearest integer.
const ROUND_MAGIC: f32 = 12_582_912.0;

/// `exp(x)` (see the module documentation).
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.3, 88.3);
    let k = (x * LOG2E + ROUND_MAGIC) - ROUND_MAGIC;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut p = 1.0 / 5040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    let scale = f32::from_bits(((k as i32 + 127) as u32) << 23);
    p * scale
}

/// `erf(x)`, Abramowitz & Stegun 7.1.26.
#[inline(always)]
pub fn erf(x: f32) -> f32 {
    const P: f32 = 0.327_591_1;
    const A: [f32; 5] = [
        0.254_829_6,
        -0.284_496_74,
        1.421_413_8,
        -1.453_152,
        1.061_405_4,
    ];
    let ax = x.abs();
    let t = 1.0 / (1.0 + P * ax);
    let poly = ((((A[4] * t + A[3]) * t + A[2]) * t + A[1]) * t + A[0]) * t;
    (1.0 - poly * exp(-ax * ax)).copysign(x)
}

/// `tanh(x)` through [`exp`].
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    (1.0 - 2.0 / (exp(2.0 * x.abs()) + 1.0)).copysign(x)
}

/// Whether the CPU has AVX2 (the element loops' vectorised path).
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_accurate() {
        for i in -8000..=8000 {
            let x = i as f32 * 0.01;
            let want = f64::from(x).exp();
            let rel = ((f64::from(exp(x)) - want) / want).abs();
            assert!(rel < 3e-7, "exp({x}): relative error {rel}");
        }
        assert!(exp(-1e9) < 2e-38 && exp(-1e9) >= 0.0);
    }

    #[test]
    fn erf_and_tanh_are_accurate() {
        for i in -1000..=1000 {
            let x = i as f32 * 0.01;
            let erf_err = (f64::from(erf(x)) - libm::erf(f64::from(x))).abs();
            assert!(erf_err < 5e-7, "erf({x}): error {erf_err}");
            let tanh_err = (f64::from(tanh(x)) - f64::from(x).tanh()).abs();
            assert!(tanh_err < 2.5e-7, "tanh({x}): error {tanh_err}");
        }
        assert_eq!(tanh(1e9), 1.0);
        assert_eq!(tanh(-1e9), -1.0);
        assert_eq!(tanh(0.0), 0.0);
    }
}
