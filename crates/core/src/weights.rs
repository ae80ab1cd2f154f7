//! Model weights from `.safetensors` files: memory-mapped, read as `f32` (from f32, f16, bf16 or f64),
//! looked up by name with the shape the model expects.
//!
//! Every failure is a [`WeightsError`] that names the file and, where it applies, the tensor. A
//! truncated or malformed file is detected from its header before any tensor is read, so it never
//! causes a panic or an allocation sized by untrusted data.

use std::borrow::Cow;
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use memmap2::Mmap;
use safetensors::tensor::{Dtype, Metadata, SafeTensors};
use thiserror::Error;

use crate::tensor::Tensor;

/// A weights file could not be read, or lacks a tensor of the expected name and shape.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum WeightsError {
    /// The file could not be opened or mapped.
    #[error("{}: cannot read weights: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// The file is not a valid safetensors file (truncated, bad header, overlapping data, …).
    #[error("{}: not a valid safetensors file: {reason}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What the parser found wrong.
        reason: String,
    },
    /// No tensor of this name exists in the file.
    #[error("{}: missing tensor `{name}`", path.display())]
    Missing {
        /// The file.
        path: PathBuf,
        /// The tensor name looked up.
        name: String,
    },
    /// The tensor exists with another shape.
    #[error("{}: tensor `{name}` has shape {found:?}, expected {expected:?}", path.display())]
    Shape {
        /// The file.
        path: PathBuf,
        /// The tensor name.
        name: String,
        /// The shape the model expects.
        expected: Vec<usize>,
        /// The shape stored in the file.
        found: Vec<usize>,
    },
    /// The tensor's element type is not one the caller can read.
    #[error("{}: tensor `{name}` has dtype {dtype}", path.display())]
    Dtype {
        /// The file.
        path: PathBuf,
        /// The tensor name.
        name: String,
        /// The stored element type.
        dtype: String,
    },
}

/// Where the bytes of a safetensors file live.
enum Storage {
    /// A read-only memory map of a file.
    Mapped(Mmap),
    /// Bytes compiled into the program (`include_bytes!`).
    Static(&'static [u8]),
    /// Bytes the caller read (from a package, a network, an archive).
    Owned(Vec<u8>),
}

impl std::ops::Deref for Storage {
    type Target = [u8];

    fn deref(&self) -> &[u8] {
        match self {
            Storage::Mapped(m) => m,
            Storage::Static(b) => b,
            Storage::Owned(b) => b,
        }
    }
}

/// A safetensors file: memory-mapped, bytes compiled into the program, or bytes in memory.
pub struct Weights {
    path: PathBuf,
    mmap: Storage,
    data_start: usize,
    metadata: Metadata,
}

impl std::fmt::Debug for Weights {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Weights")
            .field("path", &self.path)
            .field("tensors", &self.metadata.tensors().len())
            .finish()
    }
}

impl Weights {
    /// Opens and validates a safetensors file.
    ///
    /// The file is memory-mapped: it must not be modified while the `Weights` live.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, WeightsError> {
        let path = path.as_ref().to_path_buf();
        let io = |source| WeightsError::Io {
            path: path.clone(),
            cause: source,
        };
        let file = File::open(&path).map_err(io)?;
        // SAFETY: the mapping is read-only; the documented contract is that the file is not
        // modified while mapped. Every read below is bounds-checked against the mapping.
        let mmap = unsafe { Mmap::map(&file) }.map_err(io)?;
        Self::parse(path, Storage::Mapped(mmap))
    }

    /// Validates safetensors bytes compiled into the program; `name` stands for the file in
    /// errors (e.g. `<built-in default model>`).
    pub fn from_static(
        bytes: &'static [u8],
        name: impl Into<PathBuf>,
    ) -> Result<Self, WeightsError> {
        Self::parse(name.into(), Storage::Static(bytes))
    }

    /// Validates safetensors bytes held in memory; `name` stands for the file in errors.
    pub fn from_bytes(bytes: Vec<u8>, name: impl Into<PathBuf>) -> Result<Self, WeightsError> {
        Self::parse(name.into(), Storage::Owned(bytes))
    }

    fn parse(path: PathBuf, mmap: Storage) -> Result<Self, WeightsError> {
        let (header_len, metadata) =
            SafeTensors::read_metadata(&mmap).map_err(|e| WeightsError::Malformed {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        Ok(Self {
            path,
            mmap,
            data_start: 8 + header_len,
            metadata,
        })
    }

    /// The file these weights come from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether a tensor of this name exists.
    pub fn contains(&self, name: &str) -> bool {
        self.metadata.info(name).is_some()
    }

    /// The names of all tensors, sorted.
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = self.metadata.tensors().into_keys().collect();
        names.sort();
        names
    }

    /// The free-form string metadata of the file's header, if any.
    pub fn metadata(&self) -> Option<&HashMap<String, String>> {
        self.metadata.metadata().as_ref()
    }

    /// The stored shape of a tensor.
    pub fn shape_of(&self, name: &str) -> Result<Vec<usize>, WeightsError> {
        self.metadata
            .info(name)
            .map(|info| info.shape.clone())
            .ok_or_else(|| self.missing(name))
    }

    /// The tensor `name` as `f32`, which must have exactly the shape `expected`.
    pub fn get(&self, name: &str, expected: &[usize]) -> Result<Tensor, WeightsError> {
        self.check_shape(name, expected)?;
        self.get_any_shape(name)
    }

    /// Fails unless the tensor `name` exists with exactly the shape `expected`.
    fn check_shape(&self, name: &str, expected: &[usize]) -> Result<(), WeightsError> {
        let found = self.shape_of(name)?;
        if found != expected {
            return Err(WeightsError::Shape {
                path: self.path.clone(),
                name: name.to_string(),
                expected: expected.to_vec(),
                found,
            });
        }
        Ok(())
    }

    /// The tensor `name` as `f32`, whatever its shape.
    pub fn get_any_shape(&self, name: &str) -> Result<Tensor, WeightsError> {
        let info = self.metadata.info(name).ok_or_else(|| self.missing(name))?;
        let (start, end) = info.data_offsets;
        // `read_metadata` has checked that every tensor's offsets lie within the file and match its
        // shape and dtype, so this slice is in bounds.
        let bytes = &self.mmap[self.data_start + start..self.data_start + end];
        let data = match info.dtype {
            Dtype::F32 => bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
            Dtype::F16 => bytes
                .chunks_exact(2)
                .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
                .collect(),
            Dtype::BF16 => bytes
                .chunks_exact(2)
                .map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32())
                .collect(),
            Dtype::F64 => bytes
                .chunks_exact(8)
                .map(|b| {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(b);
                    f64::from_le_bytes(a) as f32
                })
                .collect(),
            other => {
                return Err(WeightsError::Dtype {
                    path: self.path.clone(),
                    name: name.to_string(),
                    dtype: format!("{other:?}, expected F32, F16, BF16 or F64"),
                });
            }
        };
        Tensor::from_vec(info.shape.clone(), data).map_err(|e| WeightsError::Malformed {
            path: self.path.clone(),
            reason: e.to_string(),
        })
    }

    /// The tensor `name` as its stored half-precision values if it is stored as `F16` (`None` for
    /// any other dtype: read those with [`get`](Self::get)); it must have exactly the shape
    /// `expected`. For kernels that keep the weights in `f16`.
    pub fn get_f16(
        &self,
        name: &str,
        expected: &[usize],
    ) -> Result<Option<Cow<'_, [half::f16]>>, WeightsError> {
        self.get_stored(name, expected, Dtype::F16, |b| {
            half::f16::from_le_bytes([b[0], b[1]])
        })
    }

    /// The tensor `name` as its stored `f32` values if it is stored as `F32` (`None` for any
    /// other dtype), with exactly the shape `expected`: read in place, without the copy of
    /// [`get`](Self::get), for code that repacks the values anyway.
    pub fn get_f32(
        &self,
        name: &str,
        expected: &[usize],
    ) -> Result<Option<Cow<'_, [f32]>>, WeightsError> {
        self.get_stored(name, expected, Dtype::F32, |b| {
            f32::from_le_bytes([b[0], b[1], b[2], b[3]])
        })
    }

    /// The tensor `name` as stored values of `T` if it is stored as `dtype`, else `None`. Read
    /// in place where the stored bytes already are `T` values (a little-endian CPU and aligned
    /// data, as safetensors writes them); else decoded value by value with `from_le`.
    fn get_stored<T: bytemuck::Pod>(
        &self,
        name: &str,
        expected: &[usize],
        dtype: Dtype,
        from_le: fn(&[u8]) -> T,
    ) -> Result<Option<Cow<'_, [T]>>, WeightsError> {
        self.check_shape(name, expected)?;
        let info = self.metadata.info(name).ok_or_else(|| self.missing(name))?;
        if info.dtype != dtype {
            return Ok(None);
        }
        let (start, end) = info.data_offsets;
        // In bounds: see `get_any_shape`.
        let bytes = &self.mmap[self.data_start + start..self.data_start + end];
        Ok(Some(match bytemuck::try_cast_slice::<u8, T>(bytes) {
            Ok(values) if cfg!(target_endian = "little") => Cow::Borrowed(values),
            _ => Cow::Owned(
                bytes
                    .chunks_exact(std::mem::size_of::<T>())
                    .map(from_le)
                    .collect(),
            ),
        }))
    }

    /// The integer tensor `name` (I32, I64, U32 or U16, such as a mesh's triangle indices) as
    /// `u32`, with its shape; negative values and values of `bound` or more are an error.
    pub fn get_indices(
        &self,
        name: &str,
        bound: u32,
    ) -> Result<(Vec<u32>, Vec<usize>), WeightsError> {
        let info = self.metadata.info(name).ok_or_else(|| self.missing(name))?;
        let (start, end) = info.data_offsets;
        // In bounds: see `get_any_shape`.
        let bytes = &self.mmap[self.data_start + start..self.data_start + end];
        let wide: Vec<i64> = match info.dtype {
            Dtype::I32 => bytes
                .chunks_exact(4)
                .map(|b| i64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])))
                .collect(),
            Dtype::U32 => bytes
                .chunks_exact(4)
                .map(|b| i64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
                .collect(),
            Dtype::U16 => bytes
                .chunks_exact(2)
                .map(|b| i64::from(u16::from_le_bytes([b[0], b[1]])))
                .collect(),
            Dtype::I64 => bytes
                .chunks_exact(8)
                .map(|b| {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(b);
                    i64::from_le_bytes(a)
                })
                .collect(),
            other => {
                return Err(WeightsError::Dtype {
                    path: self.path.clone(),
                    name: name.to_string(),
                    dtype: format!("{other:?}, expected an integer type"),
                });
            }
        };
        let values = wide
            .iter()
            .map(|&v| {
                u32::try_from(v).ok().filter(|&u| u < bound).ok_or_else(|| {
                    WeightsError::Malformed {
                        path: self.path.clone(),
                        reason: format!("tensor `{name}` holds {v}, outside 0..{bound}"),
                    }
                })
            })
            .collect::<Result<Vec<u32>, _>>()?;
        Ok((values, info.shape.clone()))
    }

    /// A view that prefixes every name with `prefix.` (a module path such as `encoder.layers.0`).
    pub fn prefix(&self, prefix: &str) -> WeightsPrefix<'_> {
        WeightsPrefix {
            weights: self,
            prefix: prefix.to_string(),
        }
    }

    fn missing(&self, name: &str) -> WeightsError {
        WeightsError::Missing {
            path: self.path.clone(),
            name: name.to_string(),
        }
    }
}

/// Weights seen from inside a module: names are relative to a dotted prefix.
#[derive(Clone, Debug)]
pub struct WeightsPrefix<'a> {
    weights: &'a Weights,
    prefix: String,
}

impl<'a> WeightsPrefix<'a> {
    /// The view one module further down: `pp("layers").pp("0")` looks up `…layers.0.<name>`.
    pub fn pp(&self, child: impl std::fmt::Display) -> WeightsPrefix<'a> {
        WeightsPrefix {
            weights: self.weights,
            prefix: self.full_name(&child.to_string()),
        }
    }

    /// The full tensor name of `name` under this prefix.
    pub fn full_name(&self, name: &str) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.prefix)
        }
    }

    /// Whether `name` exists under this prefix.
    pub fn contains(&self, name: &str) -> bool {
        self.weights.contains(&self.full_name(name))
    }

    /// The tensor `name` under this prefix, which must have the shape `expected`.
    pub fn get(&self, name: &str, expected: &[usize]) -> Result<Tensor, WeightsError> {
        self.weights.get(&self.full_name(name), expected)
    }

    /// The tensor `name` under this prefix as its stored `f16` values, `None` if it is stored in
    /// another dtype ([`Weights::get_f16`]).
    pub fn get_f16(
        &self,
        name: &str,
        expected: &[usize],
    ) -> Result<Option<Cow<'a, [half::f16]>>, WeightsError> {
        self.weights.get_f16(&self.full_name(name), expected)
    }

    /// The tensor `name` under this prefix as its stored `f32` values, `None` if it is stored in
    /// another dtype ([`Weights::get_f32`]).
    pub fn get_f32(
        &self,
        name: &str,
        expected: &[usize],
    ) -> Result<Option<Cow<'a, [f32]>>, WeightsError> {
        self.weights.get_f32(&self.full_name(name), expected)
    }

    /// The tensor `name` under this prefix if it exists (with the shape `expected`), else `None`.
    pub fn get_optional(
        &self,
        name: &str,
        expected: &[usize],
    ) -> Result<Option<Tensor>, WeightsError> {
        if self.contains(name) {
            self.get(name, expected).map(Some)
        } else {
            Ok(None)
        }
    }
}

#[cfg(test)]
mod tests {
    use safetensors::tensor::TensorView;

    use super::*;

    #[test]
    fn f16_and_f32_tensors_are_read_as_stored() {
        let halves: Vec<half::f16> = [1.5f32, -2.0, 6.1e-5]
            .iter()
            .map(|&v| half::f16::from_f32(v))
            .collect();
        let half_bytes: Vec<u8> = halves.iter().flat_map(|h| h.to_le_bytes()).collect();
        let float_bytes: Vec<u8> = [1.0f32, 2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let views = [
            (
                "half",
                TensorView::new(Dtype::F16, vec![3], &half_bytes).unwrap(),
            ),
            (
                "float",
                TensorView::new(Dtype::F32, vec![2], &float_bytes).unwrap(),
            ),
        ];
        let bytes = safetensors::serialize(views, None).unwrap();
        let weights = Weights::from_bytes(bytes, "<test>").unwrap();
        let read = weights.get_f16("half", &[3]).unwrap().unwrap();
        assert_eq!(*read, *halves);
        assert!(
            matches!(read, Cow::Borrowed(_)),
            "aligned f16 data is read in place"
        );
        assert_eq!(weights.prefix("").get_f16("float", &[2]).unwrap(), None);
        let floats = weights.prefix("").get_f32("float", &[2]).unwrap().unwrap();
        assert_eq!(*floats, [1.0, 2.0]);
        assert!(matches!(floats, Cow::Borrowed(_)), "aligned f32 data too");
        assert_eq!(weights.get_f32("half", &[3]).unwrap(), None);
        assert!(matches!(
            weights.get_f32("float", &[3]),
            Err(WeightsError::Shape { .. })
        ));
        assert!(matches!(
            weights.get_f16("half", &[2]),
            Err(WeightsError::Shape { .. })
        ));
        assert!(matches!(
            weights.get_f16("absent", &[1]),
            Err(WeightsError::Missing { .. })
        ));
    }

    #[test]
    fn unaligned_tensors_are_copied() {
        // One byte of U8 before the F16 and F32 data, which so start at odd offsets.
        let header = br#"{"pad":{"dtype":"U8","shape":[1],"data_offsets":[0,1]},"half":{"dtype":"F16","shape":[2],"data_offsets":[1,5]},"float":{"dtype":"F32","shape":[1],"data_offsets":[5,9]}}"#;
        let mut header = header.to_vec();
        while !header.len().is_multiple_of(8) {
            header.push(b' ');
        }
        let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
        bytes.extend_from_slice(&header);
        bytes.push(7);
        for v in [0.5f32, -3.0] {
            bytes.extend_from_slice(&half::f16::from_f32(v).to_le_bytes());
        }
        bytes.extend_from_slice(&0.25f32.to_le_bytes());
        let weights = Weights::from_bytes(bytes, "<test>").unwrap();
        let read = weights.get_f16("half", &[2]).unwrap().unwrap();
        assert_eq!(
            read.iter().map(|h| h.to_f32()).collect::<Vec<_>>(),
            [0.5, -3.0]
        );
        assert!(matches!(read, Cow::Owned(_)));
        let float = weights.get_f32("float", &[1]).unwrap().unwrap();
        assert_eq!(*float, [0.25]);
        assert!(matches!(float, Cow::Owned(_)));
    }
}
