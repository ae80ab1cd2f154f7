//! One-dimensional convolution with PyTorch's `nn.Conv1d` semantics (stride, dilation, groups, zero
//! or replicate padding), computed as im2col followed by a GEMM per group.

use super::matmul::{MatMut, MatRef, gemm_into};
use crate::tensor::{ShapeError, Tensor};

/// How the input is extended beyond its ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PaddingMode {
    /// Zeros (`padding_mode="zeros"`).
    #[default]
    Zeros,
    /// Copies of the first and last time step (`padding_mode="replicate"`).
    Replicate,
}

/// The hyper-parameters of a 1-D convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv1d {
    /// Step between output positions.
    pub stride: usize,
    /// Spacing between kernel taps.
    pub dilation: usize,
    /// Number of channel groups (`in_channels` and `out_channels` must divide by it).
    pub groups: usize,
    /// Time steps added before the input.
    pub pad_left: usize,
    /// Time steps added after the input.
    pub pad_right: usize,
    /// What the padding holds.
    pub padding_mode: PaddingMode,
}

impl Default for Conv1d {
    fn default() -> Self {
        Self {
            stride: 1,
            dilation: 1,
            groups: 1,
            pad_left: 0,
            pad_right: 0,
            padding_mode: PaddingMode::Zeros,
        }
    }
}

impl Conv1d {
    /// Symmetric padding of `padding` steps on both sides, as `nn.Conv1d(padding=p)`.
    pub fn with_padding(mut self, padding: usize, mode: PaddingMode) -> Self {
        self.pad_left = padding;
        self.pad_right = padding;
        self.padding_mode = mode;
        self
    }

    /// Number of output steps for `steps` input steps and a kernel of `kernel` taps (0 if none fit).
    pub fn output_len(&self, steps: usize, kernel: usize) -> usize {
        let padded = steps + self.pad_left + self.pad_right;
        let span = self.dilation * (kernel.saturating_sub(1)) + 1;
        if padded < span || self.stride == 0 {
            0
        } else {
            (padded - span) / self.stride + 1
        }
    }
}

/// `nn.Conv1d` on one sample: `x: [C_in, T]`, `weight: [C_out, C_in / groups, K]`, `bias: [C_out]`,
/// giving `[C_out, T_out]`.
pub fn conv1d(
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    spec: &Conv1d,
) -> Result<Tensor, ShapeError> {
    let (in_channels, steps) = x.dims2("conv1d")?;
    let [out_channels, in_per_group, kernel] = weight.shape()[..] else {
        return Err(ShapeError::new(
            "conv1d",
            format!("weight must be 3-D, got {:?}", weight.shape()),
        ));
    };
    let groups = spec.groups;
    if groups == 0
        || spec.stride == 0
        || spec.dilation == 0
        || kernel == 0
        || in_channels % groups != 0
        || out_channels % groups != 0
        || in_channels / groups != in_per_group
    {
        return Err(ShapeError::new(
            "conv1d",
            format!(
                "input [{in_channels}, {steps}] does not fit weight {:?} with {spec:?}",
                weight.shape()
            ),
        ));
    }
    if let Some(b) = bias
        && b.len() != out_channels
    {
        return Err(ShapeError::new(
            "conv1d",
            format!("bias has {} elements, expected {out_channels}", b.len()),
        ));
    }
    if steps == 0 && spec.padding_mode == PaddingMode::Replicate {
        return Err(ShapeError::new(
            "conv1d",
            "replicate padding needs at least one time step",
        ));
    }
    let out_steps = spec.output_len(steps, kernel);
    let mut out = Tensor::zeros([out_channels, out_steps]);
    if out_steps == 0 {
        return Ok(out);
    }
    if let Some(b) = bias {
        for (row, &bv) in out.data_mut().chunks_exact_mut(out_steps).zip(b.data()) {
            row.fill(bv);
        }
    }

    let padded = pad_time(x, spec);
    let padded_steps = steps + spec.pad_left + spec.pad_right;
    let out_per_group = out_channels / groups;
    let col_rows = in_per_group * kernel;
    let mut cols = vec![0.0f32; col_rows * out_steps];
    for g in 0..groups {
        // im2col: cols[(ci·K + k), t] = padded[g·C_in/g + ci, t·stride + k·dilation].
        for ci in 0..in_per_group {
            let src = &padded[(g * in_per_group + ci) * padded_steps..][..padded_steps];
            for k in 0..kernel {
                let dst = &mut cols[(ci * kernel + k) * out_steps..][..out_steps];
                let start = k * spec.dilation;
                for (t, d) in dst.iter_mut().enumerate() {
                    *d = src[start + t * spec.stride];
                }
            }
        }
        let w = MatRef {
            data: weight.data(),
            offset: g * out_per_group * col_rows,
            row_stride: col_rows,
            col_stride: 1,
        };
        let dst = MatMut {
            data: out.data_mut(),
            offset: g * out_per_group * out_steps,
            row_stride: out_steps,
        };
        gemm_into(
            (out_per_group, out_steps, col_rows),
            dst,
            w,
            MatRef::row_major(&cols, out_steps),
            bias.is_some(),
        );
    }
    Ok(out)
}

/// `x: [C, T]` extended by the spec's padding, as a flat `[C, T + pad_left + pad_right]` buffer.
fn pad_time(x: &Tensor, spec: &Conv1d) -> Vec<f32> {
    let steps = x.last_dim();
    let padded_steps = steps + spec.pad_left + spec.pad_right;
    let mut out = Vec::with_capacity(x.shape()[0] * padded_steps);
    for row in x.rows() {
        let (first, last) = match spec.padding_mode {
            PaddingMode::Zeros => (0.0, 0.0),
            PaddingMode::Replicate => (row[0], row[steps - 1]),
        };
        out.extend(std::iter::repeat_n(first, spec.pad_left));
        out.extend_from_slice(row);
        out.extend(std::iter::repeat_n(last, spec.pad_right));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_kernel_with_stride() {
        let x = Tensor::from_vec([1, 5], vec![1., 2., 3., 4., 5.]).unwrap();
        let w = Tensor::from_vec([1, 1, 1], vec![1.0]).unwrap();
        let spec = Conv1d {
            stride: 2,
            ..Conv1d::default()
        };
        assert_eq!(conv1d(&x, &w, None, &spec).unwrap().data(), &[1., 3., 5.]);
    }

    #[test]
    fn replicate_padding_repeats_edges() {
        let x = Tensor::from_vec([1, 3], vec![1., 2., 3.]).unwrap();
        let w = Tensor::from_vec([1, 1, 3], vec![1., 0., 0.]).unwrap();
        let spec = Conv1d::default().with_padding(1, PaddingMode::Replicate);
        assert_eq!(conv1d(&x, &w, None, &spec).unwrap().data(), &[1., 1., 2.]);
        let zeros = Conv1d::default().with_padding(1, PaddingMode::Zeros);
        assert_eq!(conv1d(&x, &w, None, &zeros).unwrap().data(), &[0., 1., 2.]);
    }

    #[test]
    fn rejects_mismatched_groups_and_short_input() {
        let x = Tensor::zeros([4, 3]);
        let w = Tensor::zeros([4, 3, 1]);
        let spec = Conv1d {
            groups: 2,
            ..Conv1d::default()
        };
        assert!(conv1d(&x, &w, None, &spec).is_err());
        let long = Tensor::zeros([4, 4, 5]);
        assert_eq!(
            conv1d(&x, &long, None, &Conv1d::default()).unwrap().shape(),
            &[4, 0]
        );
    }
}
