//! The small PyTorch modules every port is built from (`nn.Linear`, `nn.LayerNorm`), loaded by name
//! with their expected shapes.

use facetalk_core::ops;
use facetalk_core::{ShapeError, Tensor, WeightsError, WeightsPrefix};

use super::ModelError;

/// PyTorch's `nn.Linear(in_features, out_features, bias)`: tensors `weight [out, in]` and, with a
/// bias, `bias [out]`, packed at load into the panels of [`ops::InvariantLinear`], whose products
/// of any number of rows are several times faster than an unpacked matrix product on the peers'
/// shapes (docs/peers.md) and give each row the same bits however rows are batched.
#[derive(Clone, Debug)]
pub struct Linear {
    layer: ops::InvariantLinear,
}

impl Linear {
    /// Loads `weight` (and `bias` if `bias` is true) under `w` ([`load_linear`]).
    pub fn load(
        w: &WeightsPrefix<'_>,
        in_features: usize,
        out_features: usize,
        bias: bool,
    ) -> Result<Self, ModelError> {
        Ok(Self {
            layer: load_linear(w, in_features, out_features, bias)?,
        })
    }

    /// A layer from tensors already in memory (`weight [out, in]`, `bias [out]`).
    pub fn from_parts(weight: Tensor, bias: Option<Tensor>) -> Result<Self, ShapeError> {
        Ok(Self {
            layer: ops::InvariantLinear::new(&weight, bias.as_ref())?,
        })
    }

    /// `x · weightᵀ + bias` for `x: [m, in]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ShapeError> {
        let (rows, _) = x.dims2("Linear::forward")?;
        let out = self.layer.forward(x.data())?;
        Tensor::from_vec([rows, self.layer.out_features()], out)
    }

    /// The layer applied to one row of `in` values.
    pub fn forward_row(&self, x: &[f32]) -> Result<Vec<f32>, ShapeError> {
        self.layer.forward(x)
    }

    /// Number of inputs.
    pub fn in_features(&self) -> usize {
        self.layer.in_features()
    }

    /// Number of outputs.
    pub fn out_features(&self) -> usize {
        self.layer.out_features()
    }
}

/// `nn.Linear(in_features, out_features, bias)` under `w` (`weight [out, in]`, `bias [out]`),
/// packed for batch-invariant products straight from the stored values (no `f32` copy first): in
/// `f16` panels if the file stores the weight as `F16` (the same products as `f32` panels of those
/// values, half the bytes read), else in `f32`.
pub fn load_linear(
    w: &WeightsPrefix<'_>,
    in_features: usize,
    out_features: usize,
    bias: bool,
) -> Result<ops::InvariantLinear, ModelError> {
    let shape = [out_features, in_features];
    let half = w.get_f16("weight", &shape)?; // checks the weight's shape before the bias's
    let bias = if bias {
        Some(w.get("bias", &[out_features])?)
    } else {
        None
    };
    let bias = bias.as_ref();
    if let Some(half) = half {
        return Ok(ops::InvariantLinear::from_f16(
            out_features,
            in_features,
            &half,
            bias,
        )?);
    }
    Ok(match w.get_f32("weight", &shape)? {
        Some(values) => ops::InvariantLinear::from_f32(out_features, in_features, &values, bias)?,
        None => ops::InvariantLinear::new(&w.get("weight", &shape)?, bias)?,
    })
}

/// PyTorch's `nn.LayerNorm(size, eps)` with affine parameters `weight [size]`, `bias [size]`.
#[derive(Clone, Debug)]
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f32,
}

impl LayerNorm {
    /// Loads `weight` and `bias` under `w`.
    pub fn load(w: &WeightsPrefix<'_>, size: usize, eps: f32) -> Result<Self, WeightsError> {
        Ok(Self {
            weight: w.get("weight", &[size])?,
            bias: w.get("bias", &[size])?,
            eps,
        })
    }

    /// The normalisation of every row of `x: [m, size]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ShapeError> {
        ops::layer_norm(x, Some(&self.weight), Some(&self.bias), self.eps)
    }
}

/// Splits a `[rows, cols]` matrix into `parts` equal blocks of rows (PyTorch's packed
/// `in_proj_weight` / `to_qkv` layouts: q rows first, then k, then v).
pub fn split_rows(t: &Tensor, parts: usize) -> Result<Vec<Tensor>, ShapeError> {
    let shape = t.shape().to_vec();
    let rows = shape.first().copied().unwrap_or(0);
    if shape.is_empty() || parts == 0 || !rows.is_multiple_of(parts) {
        return Err(ShapeError::new(
            "split_rows",
            format!("{rows} rows cannot be split into {parts} parts"),
        ));
    }
    let per = t.len() / parts;
    let mut part_shape = shape;
    part_shape[0] = rows / parts;
    t.data()
        .chunks_exact(per.max(1))
        .take(parts)
        .map(|chunk| Tensor::from_vec(part_shape.clone(), chunk.to_vec()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_rows_keeps_order() {
        let t = Tensor::from_vec([6], (0..6).map(|v| v as f32).collect()).unwrap();
        let parts = split_rows(&t, 3).unwrap();
        assert_eq!(parts[1].data(), &[2.0, 3.0]);
        assert_eq!(parts[2].shape(), &[2]);
        assert!(split_rows(&t, 4).is_err());
        assert!(split_rows(&Tensor::zeros(Vec::<usize>::new()), 1).is_err());
    }

    #[test]
    fn linear_row_and_columns() {
        let w = Tensor::from_vec([2, 3], vec![1., 2., 3., 4., 5., 6.]).unwrap();
        let b = Tensor::from_vec([2], vec![0.5, -0.5]).unwrap();
        let lin = Linear::from_parts(w, Some(b)).unwrap();
        assert_eq!(lin.forward_row(&[1., 0., 1.]).unwrap(), vec![4.5, 9.5]);
        assert_eq!((lin.in_features(), lin.out_features()), (3, 2));
        assert!(Linear::from_parts(Tensor::zeros([2, 3]), Some(Tensor::zeros([3]))).is_err());
    }
}
