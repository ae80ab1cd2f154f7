//! Normalisations: layer norm over features, group norm and instance norm over time.
//!
//! Statistics use the biased variance, as PyTorch does, and are accumulated in `f64`.

use crate::tensor::{ShapeError, Tensor};

/// Mean and biased variance of `values`, accumulated in `f64`.
fn moments(values: impl Iterator<Item = f32> + Clone) -> (f64, f64) {
    let mut count = 0usize;
    let mut sum = 0.0f64;
    for v in values.clone() {
        sum += f64::from(v);
        count += 1;
    }
    if count == 0 {
        return (0.0, 0.0);
    }
    let mean = sum / count as f64;
    let var = values
        .map(|v| {
            let d = f64::from(v) - mean;
            d * d
        })
        .sum::<f64>()
        / count as f64;
    (mean, var)
}

fn check_affine(
    op: &'static str,
    channels: usize,
    weight: Option<&Tensor>,
    bias: Option<&Tensor>,
) -> Result<(), ShapeError> {
    for (what, t) in [("weight", weight), ("bias", bias)] {
        if let Some(t) = t
            && t.len() != channels
        {
            return Err(ShapeError::new(
                op,
                format!("{what} has {} elements, expected {channels}", t.len()),
            ));
        }
    }
    Ok(())
}

/// PyTorch's `nn.LayerNorm(C)` over the last dimension of `x`, with optional affine parameters.
pub fn layer_norm(
    x: &Tensor,
    weight: Option<&Tensor>,
    bias: Option<&Tensor>,
    eps: f32,
) -> Result<Tensor, ShapeError> {
    let cols = x.last_dim();
    check_affine("layer_norm", cols, weight, bias)?;
    let mut out = x.clone();
    if cols == 0 {
        return Ok(out);
    }
    for row in out.data_mut().chunks_exact_mut(cols) {
        let (mean, var) = moments(row.iter().copied());
        let inv = 1.0 / (var + f64::from(eps)).sqrt();
        for (c, v) in row.iter_mut().enumerate() {
            let mut y = ((f64::from(*v) - mean) * inv) as f32;
            if let Some(w) = weight {
                y *= w.data()[c];
            }
            if let Some(b) = bias {
                y += b.data()[c];
            }
            *v = y;
        }
    }
    Ok(out)
}

/// PyTorch's `nn.GroupNorm(groups, C)` for one sample `x: [C, T]`: statistics over each group of
/// `C / groups` channels and all time steps, then a per-channel affine transform.
pub fn group_norm(
    x: &Tensor,
    groups: usize,
    weight: Option<&Tensor>,
    bias: Option<&Tensor>,
    eps: f32,
) -> Result<Tensor, ShapeError> {
    let (channels, steps) = x.dims2("group_norm")?;
    if groups == 0 || channels % groups != 0 {
        return Err(ShapeError::new(
            "group_norm",
            format!("{channels} channels cannot be split into {groups} groups"),
        ));
    }
    check_affine("group_norm", channels, weight, bias)?;
    let per_group = channels / groups;
    let mut out = x.clone();
    for chunk in out.data_mut().chunks_exact_mut((per_group * steps).max(1)) {
        let (mean, var) = moments(chunk.iter().copied());
        let inv = 1.0 / (var + f64::from(eps)).sqrt();
        for v in chunk.iter_mut() {
            *v = ((f64::from(*v) - mean) * inv) as f32;
        }
    }
    apply_channel_affine(&mut out, steps, weight, bias);
    Ok(out)
}

/// PyTorch's `nn.InstanceNorm1d(C)` for one sample `x: [C, T]`: each channel normalised over time,
/// with optional per-channel affine parameters (`affine=True`).
pub fn instance_norm_time(
    x: &Tensor,
    weight: Option<&Tensor>,
    bias: Option<&Tensor>,
    eps: f32,
) -> Result<Tensor, ShapeError> {
    let (channels, _) = x.dims2("instance_norm_time")?;
    group_norm(x, channels.max(1), weight, bias, eps)
}

fn apply_channel_affine(
    x: &mut Tensor,
    steps: usize,
    weight: Option<&Tensor>,
    bias: Option<&Tensor>,
) {
    if steps == 0 {
        return;
    }
    for (c, row) in x.data_mut().chunks_exact_mut(steps).enumerate() {
        let w = weight.map_or(1.0, |w| w.data()[c]);
        let b = bias.map_or(0.0, |b| b.data()[c]);
        for v in row.iter_mut() {
            *v = *v * w + b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layer_norm_rows_have_zero_mean_unit_variance() {
        let x = Tensor::from_vec([2, 4], vec![1., 2., 3., 4., -1., 0., 5., 9.]).unwrap();
        let y = layer_norm(&x, None, None, 0.0).unwrap();
        for row in y.rows() {
            let mean: f32 = row.iter().sum::<f32>() / 4.0;
            let var: f32 = row.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 4.0;
            assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5);
        }
        assert!(layer_norm(&x, Some(&Tensor::zeros([3])), None, 1e-5).is_err());
    }

    #[test]
    fn group_norm_rejects_bad_groups() {
        let x = Tensor::zeros([6, 3]);
        assert!(group_norm(&x, 4, None, None, 1e-5).is_err());
        assert!(group_norm(&x, 3, None, None, 1e-5).is_ok());
    }
}
