//! Multi-head scaled dot-product attention with an additive float mask.

use super::activation::softmax_in_place;
use super::matmul::{MatMut, MatRef, gemm_into};
use crate::tensor::{ShapeError, Tensor};

/// `softmax(q·kᵀ·scale + mask)·v` for each of `heads` heads.
///
/// `q: [L_q, H·d]`, `k: [L_k, H·d]`, `v: [L_k, H·d_v]` hold the heads side by side (head `h` is
/// columns `h·d..(h+1)·d`, PyTorch's layout before its head split); the result is `[L_q, H·d_v]` in
/// the same layout. `mask` is added to the scaled logits: `[L_q, L_k]` for all heads or
/// `[H, L_q, L_k]` per head, with `-inf` blocking a key. A query whose keys are all blocked gets
/// zeros.
pub fn scaled_dot_product_attention(
    q: &Tensor,
    k: &Tensor,
    v: &Tensor,
    heads: usize,
    scale: f32,
    mask: Option<&Tensor>,
) -> Result<Tensor, ShapeError> {
    const OP: &str = "scaled_dot_product_attention";
    let (lq, qk_width) = q.dims2(OP)?;
    let (lk, k_width) = k.dims2(OP)?;
    let (lv, v_width) = v.dims2(OP)?;
    if heads == 0
        || qk_width != k_width
        || lk != lv
        || qk_width % heads != 0
        || v_width % heads != 0
    {
        return Err(ShapeError::new(
            OP,
            format!(
                "q {:?}, k {:?}, v {:?} do not fit {heads} heads",
                q.shape(),
                k.shape(),
                v.shape()
            ),
        ));
    }
    let per_head_mask = match mask.map(Tensor::shape) {
        None => false,
        Some([a, b]) if (*a, *b) == (lq, lk) => false,
        Some([h, a, b]) if (*h, *a, *b) == (heads, lq, lk) => true,
        Some(other) => {
            return Err(ShapeError::new(
                OP,
                format!("mask {other:?} fits neither [{lq}, {lk}] nor [{heads}, {lq}, {lk}]"),
            ));
        }
    };
    let d = qk_width / heads;
    let dv = v_width / heads;
    let mut out = Tensor::zeros([lq, v_width]);
    let mut scores = vec![0.0f32; lq * lk];
    for h in 0..heads {
        let q_h = MatRef {
            data: q.data(),
            offset: h * d,
            row_stride: qk_width,
            col_stride: 1,
        };
        let k_t = MatRef {
            data: k.data(),
            offset: h * d,
            row_stride: 1,
            col_stride: qk_width,
        };
        gemm_into(
            (lq, lk, d),
            MatMut::row_major(&mut scores, lk),
            q_h,
            k_t,
            false,
        );
        let mask_h = mask.map(|m| {
            let start = if per_head_mask { h * lq * lk } else { 0 };
            &m.data()[start..start + lq * lk]
        });
        for (i, row) in scores.chunks_exact_mut(lk.max(1)).enumerate() {
            for (j, s) in row.iter_mut().enumerate() {
                *s *= scale;
                if let Some(m) = mask_h {
                    *s += m[i * lk + j];
                }
            }
            softmax_in_place(row);
        }
        let v_h = MatRef {
            data: v.data(),
            offset: h * dv,
            row_stride: v_width,
            col_stride: 1,
        };
        let dst = MatMut {
            data: out.data_mut(),
            offset: h * dv,
            row_stride: v_width,
        };
        gemm_into(
            (lq, dv, lk),
            dst,
            MatRef::row_major(&scores, lk),
            v_h,
            false,
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_key_returns_its_value() {
        let q = Tensor::from_vec([2, 2], vec![1., 0., 0., 1.]).unwrap();
        let k = Tensor::from_vec([1, 2], vec![3., 4.]).unwrap();
        let v = Tensor::from_vec([1, 2], vec![5., 6.]).unwrap();
        let out = scaled_dot_product_attention(&q, &k, &v, 2, 1.0, None).unwrap();
        assert_eq!(out.data(), &[5., 6., 5., 6.]);
    }

    #[test]
    fn causal_mask_blocks_future() {
        let q = Tensor::from_vec([2, 1], vec![1., 1.]).unwrap();
        let k = Tensor::from_vec([2, 1], vec![1., 1.]).unwrap();
        let v = Tensor::from_vec([2, 1], vec![1., 3.]).unwrap();
        let mask = Tensor::from_vec([2, 2], vec![0., f32::NEG_INFINITY, 0., 0.]).unwrap();
        let out = scaled_dot_product_attention(&q, &k, &v, 1, 1.0, Some(&mask)).unwrap();
        assert_eq!(out.data(), &[1., 2.]);
        assert!(
            scaled_dot_product_attention(&q, &k, &v, 1, 1.0, Some(&Tensor::zeros([3, 2]))).is_err()
        );
    }
}
