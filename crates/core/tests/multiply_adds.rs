//! `ops::multiply_adds` counts exactly the multiply-adds of each kind of product. Its own test
//! binary, so that no other test's products run in the process meanwhile.

use facetalk_core::Tensor;
use facetalk_core::ops::{Conv1d, InvariantLinear, conv1d, linear, multiply_adds};

#[test]
fn every_product_counts_its_multiply_adds() {
    let x = Tensor::from_vec([3, 4], (0..12).map(|v| v as f32).collect()).unwrap();
    let w = Tensor::from_vec([5, 4], (0..20).map(|v| v as f32 * 0.1).collect()).unwrap();
    let one = Tensor::from_vec([1, 4], vec![1.0; 4]).unwrap();
    let panels = InvariantLinear::new(&w, None).unwrap();
    let signal = Tensor::from_vec([2, 10], (0..20).map(|v| v as f32).collect()).unwrap();
    let kernel = Tensor::from_vec([3, 2, 4], vec![0.5; 24]).unwrap();

    let count = |f: &dyn Fn()| {
        let before = multiply_adds();
        f();
        multiply_adds() - before
    };
    // gemm: 3 rows × 5 outputs × 4 inputs.
    assert_eq!(count(&|| drop(linear(&x, &w, None).unwrap())), 60);
    // The matrix-vector kernel: 1 × 5 × 4.
    assert_eq!(count(&|| drop(linear(&one, &w, None).unwrap())), 20);
    // Prepacked panels: 3 × 5 × 4.
    assert_eq!(count(&|| drop(panels.forward(x.data()).unwrap())), 60);
    // A convolution through gemm: 3 outputs × 7 steps × (2 channels × 4 taps).
    let spec = Conv1d::default();
    assert_eq!(
        count(&|| drop(conv1d(&signal, &kernel, None, &spec).unwrap())),
        3 * 7 * 8
    );
}
