//! Linear interpolation along time with PyTorch's `F.interpolate(mode="linear", align_corners=True)`.

use crate::tensor::{ShapeError, Tensor};

/// Resamples `x: [T_in, C]` to `[t_out, C]` by linear interpolation with aligned corners: output row
/// `j` samples input position `j·(T_in − 1)/(t_out − 1)`.
///
/// The arithmetic is PyTorch's, in `f32`: `scale = f32(T_in − 1) / f32(t_out − 1)`,
/// `src = f32(scale·j)`, `λ = src − ⌊src⌋`, `out = (1 − λ)·x[i] + λ·x[i + 1]`. Computing the positions
/// in `f64` instead drifts from PyTorch by ~1e-4 on long inputs.
pub fn linear_interpolate_time(x: &Tensor, t_out: usize) -> Result<Tensor, ShapeError> {
    let (t_in, channels) = x.dims2("linear_interpolate_time")?;
    if t_in == 0 && t_out > 0 {
        return Err(ShapeError::new(
            "linear_interpolate_time",
            "cannot interpolate an empty sequence",
        ));
    }
    let scale = if t_out > 1 {
        (t_in - 1) as f32 / (t_out - 1) as f32
    } else {
        0.0
    };
    let mut out = Tensor::zeros([t_out, channels]);
    for (j, dst) in out.data_mut().chunks_exact_mut(channels.max(1)).enumerate() {
        let src = scale * j as f32;
        let i0 = (src.floor() as usize).min(t_in - 1);
        let lambda = (src - i0 as f32).clamp(0.0, 1.0);
        let i1 = (i0 + 1).min(t_in - 1);
        let (a, b) = (x.row(i0), x.row(i1));
        let w0 = 1.0 - lambda;
        for ((d, &va), &vb) in dst.iter_mut().zip(a).zip(b) {
            *d = w0 * va + lambda * vb;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_kept_and_midpoints_averaged() {
        let x = Tensor::from_vec([3, 1], vec![0.0, 10.0, 20.0]).unwrap();
        let y = linear_interpolate_time(&x, 5).unwrap();
        assert_eq!(y.data(), &[0.0, 5.0, 10.0, 15.0, 20.0]);
        let one = linear_interpolate_time(&x, 1).unwrap();
        assert_eq!(one.data(), &[0.0]);
        assert!(linear_interpolate_time(&Tensor::zeros([0, 2]), 3).is_err());
    }
}
