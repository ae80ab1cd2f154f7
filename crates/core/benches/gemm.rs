//! GEMM throughput on the shapes facetalk's models use, on 1 and 2 threads.
//!
//! Run: `cargo bench -p facetalk-core --bench gemm`. Criterion's throughput line reads in
//! "Gelem/s", where one element is one floating-point operation (2·m·n·k per product), so it is
//! GFLOP/s.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use facetalk_core::Tensor;
use facetalk_core::ops::linear;

/// (m, k, n): m rows of input through an `n × k` weight, as `nn.Linear(k, n)` on `m` frames.
const SHAPES: [(usize, usize, usize); 4] = [
    (1, 1024, 1024),
    (64, 1024, 1024),
    (300, 512, 2048),
    (1024, 1024, 1024),
];

fn filled(rows: usize, cols: usize, seed: f32) -> Tensor {
    let data = (0..rows * cols)
        .map(|i| ((i as f32) * 0.618 + seed).sin())
        .collect();
    Tensor::from_vec([rows, cols], data).expect("shape matches data")
}

fn gemm_shapes(c: &mut Criterion) {
    let mut group = c.benchmark_group("linear");
    group.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        for (m, k, n) in SHAPES {
            let x = filled(m, k, 0.1);
            let w = filled(n, k, 0.7);
            group.throughput(Throughput::Elements((2 * m * n * k) as u64));
            let id = BenchmarkId::new(format!("{threads}thread"), format!("{m}x{k}x{n}"));
            group.bench_with_input(id, &(x, w), |b, (x, w)| {
                pool.install(|| b.iter(|| linear(x, w, None).expect("shapes fit")))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, gemm_shapes);
criterion_main!(benches);
