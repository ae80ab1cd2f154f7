//! A small row-major `f32` tensor whose shape is checked on every construction and operation.

use thiserror::Error;

/// An operation was given tensors whose shapes do not fit together.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{op}: {detail}")]
pub struct ShapeError {
    /// The operation that refused its inputs.
    pub op: &'static str,
    /// What was expected and what was found.
    pub detail: String,
}

impl ShapeError {
    /// A shape error raised by `op`.
    pub fn new(op: &'static str, detail: impl Into<String>) -> Self {
        Self {
            op,
            detail: detail.into(),
        }
    }
}

/// A dense, row-major `f32` tensor (the last dimension is contiguous).
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    shape: Vec<usize>,
    data: Vec<f32>,
}

impl Tensor {
    /// A tensor of the given shape over `data`; the element count must match the shape.
    pub fn from_vec(shape: impl Into<Vec<usize>>, data: Vec<f32>) -> Result<Self, ShapeError> {
        let shape = shape.into();
        let expected: usize = shape.iter().product();
        if expected != data.len() {
            return Err(ShapeError::new(
                "Tensor::from_vec",
                format!(
                    "shape {shape:?} needs {expected} elements, got {}",
                    data.len()
                ),
            ));
        }
        Ok(Self { shape, data })
    }

    /// A tensor of zeros.
    pub fn zeros(shape: impl Into<Vec<usize>>) -> Self {
        let shape = shape.into();
        let len = shape.iter().product();
        Self {
            shape,
            data: vec![0.0; len],
        }
    }

    /// The dimensions, outermost first.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Number of dimensions.
    pub fn rank(&self) -> usize {
        self.shape.len()
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The elements in row-major order.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The elements in row-major order, mutable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// The elements, consuming the tensor.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }

    /// The same elements under another shape with the same element count.
    pub fn reshape(self, shape: impl Into<Vec<usize>>) -> Result<Self, ShapeError> {
        Self::from_vec(shape, self.data)
    }

    /// `(rows, columns)` of a 2-D tensor, or an error naming `op`.
    pub fn dims2(&self, op: &'static str) -> Result<(usize, usize), ShapeError> {
        match self.shape[..] {
            [rows, cols] => Ok((rows, cols)),
            _ => Err(ShapeError::new(
                op,
                format!("expected a 2-D tensor, got shape {:?}", self.shape),
            )),
        }
    }

    /// Size of the last dimension (1 for a scalar).
    pub fn last_dim(&self) -> usize {
        self.shape.last().copied().unwrap_or(1)
    }

    /// Row `i` of the tensor viewed as `[len / last_dim, last_dim]`.
    ///
    /// # Panics
    /// If `i` is out of range.
    pub fn row(&self, i: usize) -> &[f32] {
        let cols = self.last_dim();
        &self.data[i * cols..(i + 1) * cols]
    }

    /// The rows of the tensor viewed as `[len / last_dim, last_dim]`.
    pub fn rows(&self) -> impl Iterator<Item = &[f32]> {
        self.data.chunks_exact(self.last_dim().max(1))
    }

    /// The transpose of a 2-D tensor.
    pub fn transpose(&self) -> Result<Self, ShapeError> {
        let (rows, cols) = self.dims2("Tensor::transpose")?;
        let mut data = vec![0.0; self.data.len()];
        for r in 0..rows {
            for c in 0..cols {
                data[c * rows + r] = self.data[r * cols + c];
            }
        }
        Ok(Self {
            shape: vec![cols, rows],
            data,
        })
    }

    /// Rows `start..end` of a 2-D tensor.
    pub fn slice_rows(&self, start: usize, end: usize) -> Result<Self, ShapeError> {
        let (rows, cols) = self.dims2("Tensor::slice_rows")?;
        if start > end || end > rows {
            return Err(ShapeError::new(
                "Tensor::slice_rows",
                format!("rows {start}..{end} out of 0..{rows}"),
            ));
        }
        Ok(Self {
            shape: vec![end - start, cols],
            data: self.data[start * cols..end * cols].to_vec(),
        })
    }

    /// Stacks 2-D tensors with equal column counts along the rows.
    pub fn concat_rows(parts: &[&Tensor]) -> Result<Self, ShapeError> {
        let cols = match parts.first() {
            Some(first) => first.dims2("Tensor::concat_rows")?.1,
            None => return Err(ShapeError::new("Tensor::concat_rows", "no tensors to join")),
        };
        let mut rows = 0;
        let mut data = Vec::new();
        for part in parts {
            let (r, c) = part.dims2("Tensor::concat_rows")?;
            if c != cols {
                return Err(ShapeError::new(
                    "Tensor::concat_rows",
                    format!("column counts differ: {cols} and {c}"),
                ));
            }
            rows += r;
            data.extend_from_slice(&part.data);
        }
        Ok(Self {
            shape: vec![rows, cols],
            data,
        })
    }

    /// Adds `other` element-wise; the shapes must be equal.
    pub fn add_assign(&mut self, other: &Tensor) -> Result<(), ShapeError> {
        if self.shape != other.shape {
            return Err(ShapeError::new(
                "Tensor::add_assign",
                format!("shapes differ: {:?} and {:?}", self.shape, other.shape),
            ));
        }
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a += b;
        }
        Ok(())
    }

    /// Adds `bias` to every row; `bias` has `last_dim` elements.
    pub fn add_row_assign(&mut self, bias: &[f32]) -> Result<(), ShapeError> {
        if bias.len() != self.last_dim() {
            return Err(ShapeError::new(
                "Tensor::add_row_assign",
                format!(
                    "bias has {} elements, rows have {}",
                    bias.len(),
                    self.last_dim()
                ),
            ));
        }
        for row in self.data.chunks_exact_mut(bias.len().max(1)) {
            for (a, b) in row.iter_mut().zip(bias) {
                *a += b;
            }
        }
        Ok(())
    }

    /// Multiplies every element by `factor`.
    pub fn scale(&mut self, factor: f32) {
        for a in &mut self.data {
            *a *= factor;
        }
    }

    /// Largest absolute element-wise difference to `other` (shapes must be equal).
    pub fn max_abs_diff(&self, other: &Tensor) -> Result<f32, ShapeError> {
        if self.shape != other.shape {
            return Err(ShapeError::new(
                "Tensor::max_abs_diff",
                format!("shapes differ: {:?} and {:?}", self.shape, other.shape),
            ));
        }
        Ok(self
            .data
            .iter()
            .zip(&other.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn construction_checks_element_count() {
        assert!(Tensor::from_vec([2, 3], vec![0.0; 6]).is_ok());
        let err = Tensor::from_vec([2, 3], vec![0.0; 5]).unwrap_err();
        assert!(err.to_string().contains("needs 6 elements, got 5"));
    }

    #[test]
    fn transpose_and_slices() {
        let t = Tensor::from_vec([2, 3], vec![1., 2., 3., 4., 5., 6.]).unwrap();
        let tt = t.transpose().unwrap();
        assert_eq!(tt.shape(), &[3, 2]);
        assert_eq!(tt.data(), &[1., 4., 2., 5., 3., 6.]);
        assert_eq!(t.slice_rows(1, 2).unwrap().data(), &[4., 5., 6.]);
        assert!(t.slice_rows(1, 3).is_err());
        let joined = Tensor::concat_rows(&[&t, &t.slice_rows(0, 1).unwrap()]).unwrap();
        assert_eq!(joined.shape(), &[3, 3]);
        assert!(Tensor::concat_rows(&[&t, &tt]).is_err());
    }

    #[test]
    fn broadcast_bias() {
        let mut t = Tensor::zeros([2, 2]);
        t.add_row_assign(&[1.0, 2.0]).unwrap();
        assert_eq!(t.data(), &[1., 2., 1., 2.]);
        assert!(t.add_row_assign(&[1.0]).is_err());
    }
}
