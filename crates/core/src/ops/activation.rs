//! Element-wise activations and the softmax, with PyTorch's definitions.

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
        for v in x.data_mut() {
            *v = self.eval(*v);
        }
    }
}

/// Exact GELU: `0.5·x·(1 + erf(x/√2))`.
#[inline]
pub fn gelu_erf(x: f32) -> f32 {
    0.5 * x * (1.0 + libm::erff(x * std::f32::consts::FRAC_1_SQRT_2))
}

/// Tanh-approximated GELU: `0.5·x·(1 + tanh(√(2/π)·(x + 0.044715·x³)))`.
#[inline]
pub fn gelu_tanh(x: f32) -> f32 {
    const SQRT_2_OVER_PI: f32 = 0.797_884_6;
    0.5 * x * (1.0 + (SQRT_2_OVER_PI * (x + 0.044_715 * x * x * x)).tanh())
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
