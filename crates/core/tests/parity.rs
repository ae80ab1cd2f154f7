//! Parity of every facetalk-core kernel with PyTorch, on the fixtures written by
//! `training/make_core_fixtures.py` (`tests/fixtures/core/`).
//!
//! Tolerance: |rust − torch| ≤ 1e-5 + 1e-5·|torch| per element (float32 rounding differences from a
//! different summation order), and exact equality for quantizer indices.

use std::path::PathBuf;

use facetalk_core::ops::{self, Activation, Conv1d, PaddingMode};
use facetalk_core::{Codebook, Tensor, Weights};
use serde::Deserialize;

const ABS_TOL: f32 = 1e-5;
const REL_TOL: f32 = 1e-5;

#[derive(Deserialize)]
struct Manifest {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    op: String,
    params: serde_json::Value,
}

fn fixtures_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/core")
}

struct Fixture {
    weights: Weights,
}

impl Fixture {
    fn tensor(&self, case: &Case, arg: &str) -> Tensor {
        let name = format!("{}/{arg}", case.name);
        self.weights
            .get_any_shape(&name)
            .unwrap_or_else(|e| panic!("{e}"))
    }

    fn optional(&self, case: &Case, arg: &str) -> Option<Tensor> {
        let name = format!("{}/{arg}", case.name);
        self.weights.contains(&name).then(|| self.tensor(case, arg))
    }
}

fn param_f32(case: &Case, key: &str) -> f32 {
    case.params[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{}: missing parameter {key}", case.name)) as f32
}

fn param_usize(case: &Case, key: &str) -> usize {
    case.params[key]
        .as_u64()
        .unwrap_or_else(|| panic!("{}: missing parameter {key}", case.name)) as usize
}

fn param_str<'a>(case: &'a Case, key: &str) -> &'a str {
    case.params[key]
        .as_str()
        .unwrap_or_else(|| panic!("{}: missing parameter {key}", case.name))
}

fn run(fx: &Fixture, case: &Case) -> Tensor {
    let t = |arg| fx.tensor(case, arg);
    let o = |arg| fx.optional(case, arg);
    match case.op.as_str() {
        "linear" => ops::linear(&t("x"), &t("weight"), o("bias").as_ref()).unwrap(),
        "matmul" => ops::matmul(&t("a"), &t("b")).unwrap(),
        "layer_norm" => ops::layer_norm(
            &t("x"),
            o("weight").as_ref(),
            o("bias").as_ref(),
            param_f32(case, "eps"),
        )
        .unwrap(),
        "group_norm" => ops::group_norm(
            &t("x"),
            param_usize(case, "groups"),
            o("weight").as_ref(),
            o("bias").as_ref(),
            param_f32(case, "eps"),
        )
        .unwrap(),
        "instance_norm" => ops::instance_norm_time(
            &t("x"),
            o("weight").as_ref(),
            o("bias").as_ref(),
            param_f32(case, "eps"),
        )
        .unwrap(),
        "activation" => {
            let act = match param_str(case, "kind") {
                "relu" => Activation::Relu,
                "leaky_relu" => Activation::LeakyRelu(param_f32(case, "slope")),
                "gelu_erf" => Activation::GeluErf,
                "gelu_tanh" => Activation::GeluTanh,
                other => panic!("unknown activation {other}"),
            };
            let mut x = t("x");
            act.apply(&mut x);
            x
        }
        "softmax" => {
            let mut x = t("x");
            ops::softmax_last_dim(&mut x);
            x
        }
        "conv1d" => {
            let mode = match param_str(case, "padding_mode") {
                "zeros" => PaddingMode::Zeros,
                "replicate" => PaddingMode::Replicate,
                other => panic!("unknown padding mode {other}"),
            };
            let spec = Conv1d {
                stride: param_usize(case, "stride"),
                dilation: param_usize(case, "dilation"),
                groups: param_usize(case, "groups"),
                ..Conv1d::default()
            }
            .with_padding(param_usize(case, "padding"), mode);
            ops::conv1d(&t("x"), &t("weight"), o("bias").as_ref(), &spec).unwrap()
        }
        "interpolate" => ops::linear_interpolate_time(&t("x"), param_usize(case, "t_out")).unwrap(),
        "attention" => ops::scaled_dot_product_attention(
            &t("q"),
            &t("k"),
            &t("v"),
            param_usize(case, "heads"),
            param_f32(case, "scale"),
            o("mask").as_ref(),
        )
        .unwrap(),
        "quantize" => {
            let book = Codebook::new(t("codebook")).unwrap();
            let q = book.quantize(&t("z")).unwrap();
            let n = q.indices.len();
            Tensor::from_vec([n], q.indices.iter().map(|&i| i as f32).collect()).unwrap()
        }
        other => panic!("{}: unknown op {other}", case.name),
    }
}

#[test]
fn every_kernel_matches_pytorch() {
    let dir = fixtures_dir();
    let manifest: Manifest =
        serde_json::from_str(&std::fs::read_to_string(dir.join("ops.json")).unwrap()).unwrap();
    let fx = Fixture {
        weights: Weights::open(dir.join("ops.safetensors")).unwrap(),
    };
    let mut ops_seen = std::collections::BTreeSet::new();
    for case in &manifest.cases {
        let got = run(&fx, case);
        let want = fx.tensor(case, "out");
        assert_eq!(got.shape(), want.shape(), "{}: shape", case.name);
        let exact = case.op == "quantize";
        for (i, (g, w)) in got.data().iter().zip(want.data()).enumerate() {
            let ok = if exact {
                g == w
            } else {
                (g - w).abs() <= ABS_TOL + REL_TOL * w.abs()
            };
            assert!(ok, "{}: element {i}: rust {g}, torch {w}", case.name);
        }
        let worst = got.max_abs_diff(&want).unwrap();
        eprintln!("{:<28} max |rust - torch| = {worst:.2e}", case.name);
        ops_seen.insert(case.op.clone());
    }
    for op in [
        "linear",
        "matmul",
        "layer_norm",
        "group_norm",
        "instance_norm",
        "activation",
        "softmax",
        "conv1d",
        "interpolate",
        "attention",
        "quantize",
    ] {
        assert!(ops_seen.contains(op), "no fixture for {op}");
    }
}
