import json
import math
from pathlib import Path

import torch
from safetensors.torch import load_file

from facetalk_train.export import load_exported
from facetalk_train.make_parity_fixtures import CASES, OUT, ROOT, write_case, write_default_case
from facetalk_train.inference import animate, model_inputs


def assert_close_json(a, b, path="io.json"):
    """Equal structure, equal integers and strings, floats within the tensors' tolerance (1e-5):
    a float such as ``min_code_margin`` comes out of float32 kernels whose rounding differs
    from one CPU to another."""
    if isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)), path
        assert math.isclose(a, b, rel_tol=1e-5, abs_tol=1e-5), (path, a, b)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for k in a:
            assert_close_json(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_close_json(x, y, f"{path}[{i}]")
    else:
        assert a == b, (path, a, b)


def test_committed_fixtures_are_reproduced(tmp_path):
    total = sum(p.stat().st_size for p in OUT.rglob("*") if p.is_file())
    assert total <= 3 * 1024 * 1024  # the default model's case holds 384-wide Whisper features
    for name, spec in CASES.items():
        committed = OUT / name
        meta = json.loads((committed / "io.json").read_text())
        fresh = write_case(name, spec, tmp_path, meta["seed"])
        assert_close_json(json.loads((fresh / "io.json").read_text()), meta)
        assert json.loads((fresh / "model.json").read_text())["architecture"] == \
            json.loads((committed / "model.json").read_text())["architecture"]
        for file in ("model.safetensors", "io.safetensors"):
            a, b = load_file(committed / file), load_file(fresh / file)
            assert a.keys() == b.keys(), file
            for k in a:
                assert torch.allclose(a[k], b[k], atol=1e-5, rtol=1e-5), (name, file, k)


def test_exported_fixture_models_reproduce_their_outputs():
    for name in CASES:
        d = OUT / name
        model, config = load_exported(d)
        io, meta = load_file(d / "io.safetensors"), json.loads((d / "io.json").read_text())
        batch = model_inputs(io["audio"], config, meta["style"])
        assert batch["num_frames"] == meta["num_frames"]
        if "features" in io:
            assert torch.allclose(batch["mel"][0], io["features"], atol=1e-5)
        out = model.generate(batch, meta["num_frames"])
        assert torch.allclose(out["motion"][0], io["motion"], atol=1e-5)
        if "code_indices" in meta:
            assert out["codes"][0].tolist() == meta["code_indices"]
        assert ("detectors" in out) == ("detectors" in io), name
        if "detectors" in io:
            assert torch.allclose(out["detectors"][0], io["detectors"], atol=1e-5)
        output = torch.from_numpy(animate(model, config, io["audio"].numpy(), meta["style"]))
        assert torch.allclose(output, io["output"], atol=1e-5), name


def test_the_default_model_case_is_reproduced(tmp_path):
    committed = OUT / "default_model"
    fresh = write_default_case(ROOT / "assets" / "model", ROOT / "assets" / "samples" / "hello.wav", tmp_path)
    fresh_meta, meta = json.loads((fresh / "io.json").read_text()), json.loads((committed / "io.json").read_text())
    # The smallest gap between a frame's nearest and second-nearest code (squared distances of
    # 32-wide features) moves with the features' cross-CPU rounding far more than the features
    # do: 6.73e-3 on the AVX-512 machine that wrote the fixture, 6.35e-3 on an AVX2 one
    # (2026-12-25), with the same codes. What it guards is that the codes are well separated
    # (then `code_indices`, compared exactly, cannot flip), so it is held to that.
    margins = fresh_meta.pop("min_code_margin"), meta.pop("min_code_margin")
    assert min(margins) > 1e-3 and abs(margins[0] - margins[1]) < 1e-3, margins
    assert_close_json(fresh_meta, meta)
    a, b = load_file(committed / "io.safetensors"), load_file(fresh / "io.safetensors")
    assert a.keys() == b.keys()
    # The Whisper encoder's hidden states (values up to ~10) come out of PyTorch's CPU kernels up
    # to 3.3e-5 apart on AVX2 and AVX-512 machines (measured on 2026-12-22 against the fixture
    # written on an AVX-512 one), and the intermediates after it carry that; 1e-4 is the
    # tolerance the Rust parity test holds them to. A changed model moves them by far more.
    for k in a:
        assert torch.allclose(a[k], b[k], atol=1e-4, rtol=1e-5), k
