"""Regenerates the PyTorch parity fixtures of facetalk-core's kernels.

Writes ``tests/fixtures/core/ops.safetensors`` (inputs and PyTorch outputs, float32) and
``tests/fixtures/core/ops.json`` (one record per case: name, op, parameters). The Rust test
``crates/core/tests/parity.rs`` reads both. Tensor ``<case>/<arg>`` is argument ``arg`` of ``case``;
``<case>/out`` is what PyTorch computed.

Usage: ``python training/make_core_fixtures.py`` (CPU, deterministic for a torch version).
"""

import json
import math
from pathlib import Path

import torch
import torch.nn.functional as F
from safetensors.torch import save_file

ROOT = Path(__file__).resolve().parent.parent
OUT_DIR = ROOT / "tests" / "fixtures" / "core"


class Cases:
    """Collects cases and their tensors."""

    def __init__(self, seed: int):
        self.generator = torch.Generator().manual_seed(seed)
        self.records = []
        self.tensors = {}

    def randn(self, *shape, scale=1.0):
        return torch.randn(*shape, generator=self.generator) * scale

    def add(self, name, op, params, inputs, out):
        assert name not in {r["name"] for r in self.records}, name
        self.records.append({"name": name, "op": op, "params": params})
        for arg, value in inputs.items():
            if value is not None:
                self.tensors[f"{name}/{arg}"] = value.detach().float().clone().contiguous()
        self.tensors[f"{name}/out"] = out.detach().float().clone().contiguous()


def linear_cases(c: Cases):
    for name, (m, k, n, bias) in {
        "linear_row": (1, 64, 48, True),
        "linear_small": (7, 33, 19, True),
        "linear_nobias": (20, 96, 80, False),
    }.items():
        x, w = c.randn(m, k), c.randn(n, k, scale=1 / math.sqrt(k))
        b = c.randn(n) if bias else None
        c.add(name, "linear", {}, {"x": x, "weight": w, "bias": b}, F.linear(x, w, b))
    a, b = c.randn(5, 12), c.randn(12, 9)
    c.add("matmul", "matmul", {}, {"a": a, "b": b}, a @ b)


def norm_cases(c: Cases):
    x = c.randn(6, 40, scale=3.0) + 1.5
    w, b = 1 + 0.1 * c.randn(40), 0.1 * c.randn(40)
    c.add("layer_norm", "layer_norm", {"eps": 1e-5}, {"x": x, "weight": w, "bias": b},
          F.layer_norm(x, (40,), w, b, 1e-5))
    for name, (channels, steps, groups) in {
        "group_norm_4": (12, 50, 4),
        "group_norm_per_channel": (8, 37, 8),
    }.items():
        x = c.randn(channels, steps, scale=2.0) + 0.5
        w, b = 1 + 0.1 * c.randn(channels), 0.1 * c.randn(channels)
        out = F.group_norm(x[None], groups, w, b, 1e-5)[0]
        c.add(name, "group_norm", {"groups": groups, "eps": 1e-5}, {"x": x, "weight": w, "bias": b}, out)
    x = c.randn(8, 30, scale=2.0) - 1.0
    c.add("instance_norm", "instance_norm", {"eps": 1e-5}, {"x": x},
          F.instance_norm(x[None], eps=1e-5)[0])
    w, b = 1 + 0.1 * c.randn(8), 0.1 * c.randn(8)
    c.add("instance_norm_affine", "instance_norm", {"eps": 1e-5}, {"x": x, "weight": w, "bias": b},
          F.instance_norm(x[None], weight=w, bias=b, eps=1e-5)[0])


def activation_cases(c: Cases):
    x = torch.linspace(-6, 6, 1001)
    c.add("relu", "activation", {"kind": "relu"}, {"x": x}, F.relu(x))
    c.add("leaky_relu", "activation", {"kind": "leaky_relu", "slope": 0.2}, {"x": x}, F.leaky_relu(x, 0.2))
    c.add("gelu_erf", "activation", {"kind": "gelu_erf"}, {"x": x}, F.gelu(x))
    c.add("gelu_tanh", "activation", {"kind": "gelu_tanh"}, {"x": x}, F.gelu(x, approximate="tanh"))
    x = c.randn(5, 17, scale=10.0)
    c.add("softmax", "softmax", {}, {"x": x}, F.softmax(x, dim=-1))


def conv_cases(c: Cases):
    specs = {
        # wav2vec 2.0's first feature convolution: 1 channel, kernel 10, stride 5, no bias.
        "conv_wav2vec_first": dict(cin=1, cout=8, k=10, stride=5, steps=203, bias=False),
        "conv_stride2": dict(cin=6, cout=4, k=3, stride=2, steps=41, bias=True),
        # CodeTalker's squasher/expander: kernel 5, replicate padding 2.
        "conv_replicate": dict(cin=8, cout=8, k=5, pad=2, mode="replicate", steps=23, bias=True),
        # wav2vec 2.0's grouped positional convolution (SamePad is applied by the model, not here).
        "conv_grouped": dict(cin=8, cout=8, k=16, pad=8, groups=4, steps=40, bias=True),
        "conv_dilated": dict(cin=3, cout=5, k=3, pad=2, dilation=2, steps=19, bias=True),
    }
    for name, s in specs.items():
        groups, pad = s.get("groups", 1), s.get("pad", 0)
        mode = s.get("mode", "zeros")
        x = c.randn(s["cin"], s["steps"])
        w = c.randn(s["cout"], s["cin"] // groups, s["k"], scale=1 / math.sqrt(s["cin"] // groups * s["k"]))
        b = c.randn(s["cout"]) if s["bias"] else None
        conv = torch.nn.Conv1d(s["cin"], s["cout"], s["k"], stride=s.get("stride", 1), padding=pad,
                               dilation=s.get("dilation", 1), groups=groups, bias=s["bias"], padding_mode=mode)
        with torch.no_grad():
            conv.weight.copy_(w)
            if b is not None:
                conv.bias.copy_(b)
            out = conv(x[None])[0]
        params = {"stride": s.get("stride", 1), "dilation": s.get("dilation", 1), "groups": groups,
                  "padding": pad, "padding_mode": mode}
        c.add(name, "conv1d", params, {"x": x, "weight": w, "bias": b}, out)


def interpolate_cases(c: Cases):
    # VOCASET's 50 Hz -> 30 Hz resampling of wav2vec features, T = int(S / 50 * 30); the long case
    # shows the float32 position arithmetic.
    for steps, channels in [(74, 16), (149, 8), (205, 4), (590, 3), (20, 5)]:
        t_out = int(steps / 50.0 * 30) if steps != 20 else 47
        x = c.randn(steps, channels)
        out = F.interpolate(x.T[None], size=t_out, mode="linear", align_corners=True)[0].T
        c.add(f"interpolate_{steps}_to_{t_out}", "interpolate", {"t_out": t_out}, {"x": x}, out)


def attention_cases(c: Cases):
    heads, d, dv, lq, lk = 4, 8, 5, 6, 9
    q, k, v = c.randn(lq, heads * d), c.randn(lk, heads * d), c.randn(lk, heads * dv)
    scale = 1 / math.sqrt(d)
    slopes = torch.tensor([2.0 ** (-2 * (h + 1)) for h in range(heads)])
    i = torch.arange(lq)[:, None]
    j = torch.arange(lk)[None, :]
    bias = -slopes[:, None, None] * torch.div(i - j, 3, rounding_mode="floor").clamp(min=0)
    per_head = torch.where(j <= i + 3, bias, torch.tensor(float("-inf")))
    shared = c.randn(lq, lk)

    def reference(mask):
        qh = q.view(lq, heads, d).transpose(0, 1)
        kh = k.view(lk, heads, d).transpose(0, 1)
        vh = v.view(lk, heads, dv).transpose(0, 1)
        out = F.scaled_dot_product_attention(qh, kh, vh, attn_mask=mask, scale=scale)
        return out.transpose(0, 1).reshape(lq, heads * dv)

    for name, mask in {"attention_nomask": None, "attention_shared_mask": shared,
                       "attention_per_head_mask": per_head}.items():
        c.add(name, "attention", {"heads": heads, "scale": scale},
              {"q": q, "k": k, "v": v, "mask": mask}, reference(mask))


def quantizer_cases(c: Cases):
    codebook, z = c.randn(64, 16), c.randn(50, 16) * 1.2
    distance = (z ** 2).sum(1, keepdim=True) + (codebook ** 2).sum(1) - 2 * z @ codebook.T
    indices = distance.argmin(1)
    c.add("quantizer", "quantize", {}, {"z": z, "codebook": codebook}, indices.float())


def main():
    cases = Cases(seed=20261214)
    for make in (linear_cases, norm_cases, activation_cases, conv_cases, interpolate_cases,
                 attention_cases, quantizer_cases):
        make(cases)
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    save_file(cases.tensors, str(OUT_DIR / "ops.safetensors"), metadata={"torch": torch.__version__})
    manifest = {"generator": "training/make_core_fixtures.py", "torch": torch.__version__,
                "cases": cases.records}
    (OUT_DIR / "ops.json").write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"{len(cases.records)} cases, {len(cases.tensors)} tensors -> {OUT_DIR}")


if __name__ == "__main__":
    main()
