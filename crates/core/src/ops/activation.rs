//! Element-wise activations and the softmax, with PyTorch's definitions. The GELUs are computed
//! with [`fast_math`]'s `erf` and `tanh` (within 5e-7 of the exact functions),
//! the same bits on the scalar and the vectorised path.

use super::fast_math::{self, has_avx2};
use crate::tensor::Tensor;

/// An element-wise activation, as a model config names it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Activation {
    /// `max(x, 0)`.
    Relu,
    /// `x` for `x ≥ 0`, `slope·x` otherwise (PyTorch's `LeakyReLU(negative_slope)`).
    LeakyRelu(f32),
    /// The exact GELU, `x·Φ(x)` (PyTorch's `GELU()`).
    GeluErf,
    /// The tanh approximation of GELU (PyTorch's `GELU(approximate="tanh")`).
    GeluTanh,
}

impl Activation {
    /// The activation of one value.
    #[inline]
    pub fn eval(self, x: f32) -> f32 {
        match self {
            Self::Relu => x.max(0.0),
            Self::LeakyRelu(slope) => {
                if x >= 0.0 {
                    x
                } else {
                    slope * x
                }
            }
            Self::GeluErf => gelu_erf(x),
            Self::GeluTanh => gelu_tanh(x),
        }
    }

    /// Applies the activation to every element of `x` in place.
    pub fn apply(self, x: &mut Tensor) {
        self.apply_slice(x.data_mut());
    }

    /// Applies the activation to every value in place (vectorised with AVX2 where the CPU has
    /// it; the same bits as [`eval`](Self::eval) either way).
    pub fn apply_slice(self, values: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: AVX2 was detected.
            unsafe { apply_avx2(self, values) };
            return;
        }
        apply_generic(self, values);
    }
}

#[inline(always)]
fn apply_generic(activation: Activation, values: &mut [f32]) {
    // One loop per activation, so that each is vectorised on its own.
    match activation {
        Activation::GeluErf => values.iter_mut().for_each(|v| *v = gelu_erf(*v)),
        Activation::GeluTanh => values.iter_mut().for_each(|v| *v = gelu_tanh(*v)),
        other => values.iter_mut().for_each(|v| *v = other.eval(*v)),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn apply_avx2(activation: Activation, values: &mut [f32]) {
    apply_generic(activation, values);
}

/// GELU: `0.5·x·(1 + erf(x/√2))` (PyTorch's `GELU()`; erf within 5e-7, see
/// [`fast_math::erf`]).
#[inline(always)]
pub fn gelu_erf(x: f32) -> f32 {
    0.5 * x * (1.0 + fast_math::erf(x * std::f32::consts::FRAC_1_SQRT_2))
}

/// Tanh-approximated GELU: `0.5·x·(1 + tanh(√(2/π)·(x + 0.044715·x³)))` (tanh within 2.5e-7,
/// see [`fast_math::tanh`]).
#[inline(always)]
pub fn gelu_tanh(x: f32) -> f32 {
    const SQRT_2_OVER_PI: f32 = 0.797_884_6;
    0.5 * x * (1.0 + fast_math::tanh(SQRT_2_OVER_PI * (x + 0.044_715 * x * x * x)))
}

/// Softmax of one row in place, stable against large values; `-inf` entries get weight 0.
///
/// A row whose entries are all `-inf` (every key masked) becomes all zeros rather than NaN.
pub fn softmax_in_place(row: &mut [f32]) {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if max == f32::NEG_INFINITY {
        row.fill(0.0);
        return;
    }
    let mut sum = 0.0f32;
    for v in row.iter_mut() {
        *v = (*v - max).exp();
        sum += *v;
    }
    let inv = 1.0 / sum;
    for v in row.iter_mut() {
        *v *= inv;
    }
}

/// Softmax over the last dimension, in place.
pub fn softmax_last_dim(x: &mut Tensor) {
    let cols = x.last_dim().max(1);
    for row in x.data_mut().chunks_exact_mut(cols) {
        softmax_in_place(row);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        assert_eq!(Activation::Relu.eval(-2.0), 0.0);
        assert_eq!(Activation::LeakyRelu(0.2).eval(-2.0), -0.4);
        assert!((gelu_erf(1.0) - 0.841_344_7).abs() < 1e-6);
        assert!((gelu_tanh(1.0) - 0.841_192).abs() < 1e-6);
    }

    #[test]
    fn gelus_match_their_exact_definitions_on_both_paths() {
        let x: Vec<f32> = (-800..=800).map(|i| i as f32 * 0.01).collect();
        for (activation, exact) in [
            (
                Activation::GeluErf,
                (|x: f64| 0.5 * x * (1.0 + libm::erf(x * std::f64::consts::FRAC_1_SQRT_2)))
                    as fn(f64) -> f64,
            ),
            (Activation::GeluTanh, |x: f64| {
                0.5 * x
                    * (1.0
                        + ((2.0 / std::f64::consts::PI).sqrt() * (x + 0.044_715 * x * x * x))
                            .tanh())
            }),
        ] {
            let mut fast = x.clone();
            activation.apply_slice(&mut fast);
            let mut portable = x.clone();
            apply_generic(activation, &mut portable);
            assert_eq!(
                fast, portable,
                "{activation:?}: the vectorised and portable paths differ"
            );
            for (g, &x) in fast.iter().zip(&x) {
                assert_eq!(*g, activation.eval(x));
                let want = exact(f64::from(x));
                assert!(
                    (f64::from(*g) - want).abs() < 1e-6,
                    "{activation:?}({x}) = {g}, want {want}"
                );
            }
        }
    }

    #[test]
    fn softmax_masks_and_normalises() {
        let mut row = [0.0, f32::NEG_INFINITY, 0.0, 1000.0];
        softmax_in_place(&mut row);
        assert_eq!(row[1], 0.0);
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        let mut all_masked = [f32::NEG_INFINITY; 3];
        softmax_in_place(&mut all_masked);
        assert_eq!(all_masked, [0.0; 3]);
    }
}
