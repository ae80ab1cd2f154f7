//! The vector quantizer of the paper's eq. 1: each vector is replaced by its nearest codebook entry,
//! `z_q = argmin_{e_i} ‖z − e_i‖²`.

use crate::ops::matmul_transposed;
use crate::tensor::{ShapeError, Tensor};

/// A codebook of `K` entries of dimension `D`, with their squared norms cached.
#[derive(Clone, Debug)]
pub struct Codebook {
    entries: Tensor,
    squared_norms: Vec<f32>,
}

/// The result of quantizing a batch of vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct Quantized {
    /// Index of the chosen entry for each input vector.
    pub indices: Vec<usize>,
    /// The chosen entries, `[N, D]`.
    pub vectors: Tensor,
}

impl Codebook {
    /// A codebook from its entries, `[K, D]` with `K ≥ 1`.
    pub fn new(entries: Tensor) -> Result<Self, ShapeError> {
        let (count, _) = entries.dims2("Codebook::new")?;
        if count == 0 {
            return Err(ShapeError::new(
                "Codebook::new",
                "the codebook has no entries",
            ));
        }
        let squared_norms = entries
            .rows()
            .map(|e| e.iter().map(|v| v * v).sum())
            .collect();
        Ok(Self {
            entries,
            squared_norms,
        })
    }

    /// Number of entries `K`.
    pub fn len(&self) -> usize {
        self.squared_norms.len()
    }

    /// Always false: a codebook has at least one entry.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Dimension `D` of each entry.
    pub fn dim(&self) -> usize {
        self.entries.last_dim()
    }

    /// The entries, `[K, D]`.
    pub fn entries(&self) -> &Tensor {
        &self.entries
    }

    /// Nearest entry by squared L2 distance for each row of `z: [N, D]`; ties go to the lowest index.
    ///
    /// Distances are formed as `‖z‖² + ‖e‖² − 2·z·e`, as PyTorch's VQ-VAE code does, with the products
    /// on the GEMM kernel.
    pub fn quantize(&self, z: &Tensor) -> Result<Quantized, ShapeError> {
        let (_, dim) = z.dims2("Codebook::quantize")?;
        if dim != self.dim() {
            return Err(ShapeError::new(
                "Codebook::quantize",
                format!("vectors have {dim} dimensions, the codebook {}", self.dim()),
            ));
        }
        let dots = matmul_transposed(z, &self.entries)?;
        let indices: Vec<usize> = z
            .rows()
            .zip(dots.rows())
            .map(|(zr, dr)| {
                let z_norm: f32 = zr.iter().map(|v| v * v).sum();
                let mut best = 0;
                let mut best_distance = f32::INFINITY;
                for (i, (&dot, &e_norm)) in dr.iter().zip(&self.squared_norms).enumerate() {
                    let distance = z_norm + e_norm - 2.0 * dot;
                    if distance < best_distance {
                        best_distance = distance;
                        best = i;
                    }
                }
                best
            })
            .collect();
        let vectors = self.lookup(&indices)?;
        Ok(Quantized { indices, vectors })
    }

    /// The entries at `indices`, `[N, D]`.
    pub fn lookup(&self, indices: &[usize]) -> Result<Tensor, ShapeError> {
        let dim = self.dim();
        let mut data = Vec::with_capacity(indices.len() * dim);
        for &i in indices {
            if i >= self.len() {
                return Err(ShapeError::new(
                    "Codebook::lookup",
                    format!("index {i} out of a codebook of {}", self.len()),
                ));
            }
            data.extend_from_slice(self.entries.row(i));
        }
        Tensor::from_vec([indices.len(), dim], data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn picks_nearest_and_lowest_on_ties() {
        let book =
            Codebook::new(Tensor::from_vec([3, 2], vec![0., 0., 1., 1., 1., 1.]).unwrap()).unwrap();
        let z = Tensor::from_vec([3, 2], vec![0.1, -0.1, 0.9, 1.2, 0.5, 0.5]).unwrap();
        let q = book.quantize(&z).unwrap();
        // (0.5, 0.5) is equally far from entry 0 and entries 1/2: the lowest index wins.
        assert_eq!(q.indices, vec![0, 1, 0]);
        assert_eq!(q.vectors.row(1), &[1., 1.]);
        assert!(book.quantize(&Tensor::zeros([1, 3])).is_err());
        assert!(book.lookup(&[3]).is_err());
        assert!(Codebook::new(Tensor::zeros([0, 2])).is_err());
    }
}
