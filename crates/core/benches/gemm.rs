//! GEMM throughput on the shapes facetalk's models use, on 1 and 2 threads, and the
//! batch-invariant layer (`InvariantLinear`) on the Whisper encoder's few-row products with `f32`
//! and with `f16` weight panels.
//!
//! Run: `cargo bench -p facetalk-core --bench gemm` (`-- invariant_linear` for the latter only).
//! Criterion's throughput line reads in "Gelem/s", where one element is one floating-point
//! operation (2·m·n·k per product), so it is GFLOP/s; for `invariant_linear` the second figure,
//! in B/s, is the packed weight read per second (each product reads its panels once).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use facetalk_core::Tensor;
use facetalk_core::ops::{InvariantLinear, f16, linear};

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

/// (m, k, n) of the Whisper `tiny.en` encoder's products as a stream runs them: 1 or 2 rows
/// through the 384 → 384 projections, the MLP's 384 → 1536 and 1536 → 384.
const WHISPER_SHAPES: [(usize, usize, usize); 6] = [
    (1, 384, 384),
    (1, 384, 1536),
    (1, 1536, 384),
    (2, 384, 384),
    (2, 384, 1536),
    (2, 1536, 384),
];

fn invariant_linear_panels(c: &mut Criterion) {
    let mut group = c.benchmark_group("invariant_linear");
    group.sample_size(20);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool");
    for (m, k, n) in WHISPER_SHAPES {
        let x = filled(m, k, 0.1);
        let halves: Vec<f16> = filled(n, k, 0.7)
            .data()
            .iter()
            .map(|&v| f16::from_f32(v))
            .collect();
        let bias = filled(1, n, 0.3).reshape([n]).expect("n values");
        let f16_layer = InvariantLinear::from_f16(n, k, &halves, Some(&bias)).expect("shapes fit");
        let f32_layer = f16_layer.widened();
        for (name, layer) in [("f32", &f32_layer), ("f16", &f16_layer)] {
            group.throughput(Throughput::ElementsAndBytes {
                elements: (2 * m * n * k) as u64,
                bytes: layer.weight_bytes() as u64,
            });
            let id = BenchmarkId::new(format!("1thread_{name}"), format!("{m}x{k}x{n}"));
            let mut out = vec![0.0f32; m * n];
            group.bench_function(id, |b| {
                pool.install(|| {
                    b.iter(|| {
                        layer.forward_into(x.data(), &mut out).expect("shapes fit");
                    })
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, gemm_shapes, invariant_linear_panels);
criterion_main!(benches);
