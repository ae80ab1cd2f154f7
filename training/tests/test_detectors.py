"""The frame detectors (facetalk_train.detectors, fit_detectors): floors, fitting, the model's
output, and the refusals."""

import numpy as np
import pytest
import torch

from facetalk_train.arkit import JAW_OPEN, MOUTH_CLOSE
from facetalk_train.detectors import DetectorsConfig, Ramp, apply
from facetalk_train.export import build_config
from facetalk_train.fit_detectors import L2, fit, grid, main, phone_frames
from facetalk_train.models import build_model

FLOORS = {"seal": {"from": 0.2, "to": 0.4}, "open": {"from": 0.5, "to": 0.7, "jaw_open": 0.3}}


def test_floors_raise_the_seal_and_the_jaw_and_never_lower_them():
    motion = np.zeros((3, 52), np.float32)
    motion[2, MOUTH_CLOSE], motion[2, JAW_OPEN] = 0.9, 0.8
    probs = np.array([[0.3, 0.6], [0.1, 0.1], [0.1, 0.1]], np.float32)
    out = apply(motion, probs, FLOORS)
    assert out[0, MOUTH_CLOSE] == pytest.approx(0.5) and out[0, JAW_OPEN] == pytest.approx(0.15)
    assert out[1, MOUTH_CLOSE] == 0 and out[1, JAW_OPEN] == 0
    assert out[2, MOUTH_CLOSE] == pytest.approx(0.9) and out[2, JAW_OPEN] == pytest.approx(0.8)
    assert np.array_equal(np.delete(out, [MOUTH_CLOSE, JAW_OPEN], 1), np.delete(motion, [MOUTH_CLOSE, JAW_OPEN], 1))
    assert np.array_equal(apply(motion, probs, {"seal": None, "open": None}), motion)
    with pytest.raises(ValueError, match="from < to"):
        Ramp(0.6, 0.4)
    with pytest.raises(ValueError, match="jaw_open"):
        Ramp(0.2, 0.4, 1.5)


def test_the_grid_starts_without_floors_and_round_trips():
    configs = grid()
    assert configs[0] == DetectorsConfig(None, None)
    assert len(configs) == len({str(c.to_dict()) for c in configs})
    for c in configs:
        assert DetectorsConfig.from_dict(c.to_dict()) == c


def test_fit_learns_both_units_on_the_raw_features():
    g = torch.Generator().manual_seed(0)
    x = 3.0 + 5.0 * torch.randn(40000, 6, generator=g)  # far from standardised
    y = torch.stack([(x[:, 0] > 3.0), (x[:, 1] + x[:, 2] > 6.0)], 1).float()
    weight, bias = fit(x, y)
    accuracy = (((x @ weight.t() + bias) > 0).float() == y).float().mean(0)
    assert (accuracy > 0.95).all(), accuracy


def test_fit_finds_the_one_minimum_whatever_the_order_of_the_frames():
    g = torch.Generator().manual_seed(1)
    x = torch.randn(5000, 4, generator=g)
    y = torch.stack([(x[:, 0] + 0.5 * torch.randn(5000, generator=g) > 0.0),
                     (x[:, 1] > 1.0)], 1).float()
    weight, bias = fit(x, y)
    perm = torch.randperm(5000, generator=g)
    weight2, bias2 = fit(x[perm], y[perm])
    assert torch.allclose(weight, weight2, atol=1e-5) and torch.allclose(bias, bias2, atol=1e-5)
    # at the minimum: the gradient of the penalised cross-entropy vanishes
    w = weight.double().requires_grad_()
    b = bias.double().requires_grad_()
    sd = x.double().std(0) + 1e-5
    loss = torch.nn.functional.binary_cross_entropy_with_logits(x.double() @ w.t() + b, y.double()) \
        + 0.5 * L2 * ((w * sd) ** 2).sum()
    loss.backward()
    assert w.grad.abs().max() < 1e-5 and b.grad.abs().max() < 1e-5


def test_phone_frames_follow_the_phones():
    phones = [(0.0, 0.1, "sil"), (0.1, 0.2, "AA1"), (0.2, 0.3, "M"), (0.3, 0.4, "ah0")]
    assert phone_frames(phones, 12, 30).tolist() == [0, 0, 0, 1, 1, 1, 0, 0, 0, 1, 1, 1]
    assert phone_frames(phones, 12, 30, {"m", "b", "p"}).tolist() == [0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0, 0]
    assert phone_frames(phones, 10, 30).tolist() == [0, 0, 0, 1, 1, 1, 0, 0, 0, 1]  # cut at the end


def test_the_model_returns_probabilities_and_export_needs_a_seal_fraction():
    from conftest import TINY_PRIOR, TINY_STAGE2
    from facetalk_train.models import VQVAE, VQVAEConfig

    prior = VQVAE(VQVAEConfig(**dict(TINY_PRIOR, motion_dim=52)))
    model = build_model(dict(TINY_STAGE2, system="two_stage", motion_dim=52, detectors=FLOORS), prior).eval()
    batch = {"mel": torch.randn(1, 120, 80), "style": torch.tensor([0])}
    out = model.generate(batch, 30)
    assert out["detectors"].shape == (1, 30, 2)
    assert ((out["detectors"] > 0) & (out["detectors"] < 1)).all()
    with pytest.raises(ValueError, match="seal_fraction"):
        build_config(model, {"data": {"motion_space": "arkit52", "mouth_close": "weight"}}, ["a"], None, 0)
    build_config(model, {"data": {"motion_space": "arkit52", "mouth_close": "seal_fraction"}}, ["a"], None, 0)


def test_refuses_a_checkpoint_without_a_seal_fraction(trained, tmp_path):
    with pytest.raises(SystemExit, match="seal fraction"):
        main(["--checkpoint", str(trained["two_stage"] / "checkpoint.pt"), "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match="two_stage"):
        main(["--checkpoint", str(trained["no_codebook"] / "checkpoint.pt"), "--out", str(tmp_path)])


def test_real_frames_are_labelled_from_the_aligned_phones(tmp_path):
    import json

    from conftest import TINY_PRIOR, TINY_STAGE2
    from facetalk_train.data import write_wav
    from facetalk_train.features import FrontEndConfig
    from facetalk_train.fit_detectors import real_frames
    from facetalk_train.models import VQVAE, VQVAEConfig

    prior = VQVAE(VQVAEConfig(**dict(TINY_PRIOR, motion_dim=52)))
    model = build_model(dict(TINY_STAGE2, system="two_stage", motion_dim=52), prior).eval()
    (tmp_path / "audio").mkdir()
    (tmp_path / "phones").mkdir()
    rng = np.random.default_rng(0)
    write_wav(tmp_path / "audio/a.wav", (0.1 * rng.standard_normal(16000)).astype(np.float32))
    (tmp_path / "phones/a.tsv").write_text("0.0\t0.2\tsil\n0.2\t0.3\tM\n0.3\t0.5\tAA1\n0.5\t1.0\tsil\n")
    entry = {"name": "a", "source": "test", "alignment": "automatic", "audio": "audio/a.wav", "phones": "phones/a.tsv"}
    (tmp_path / "manifest.json").write_text(json.dumps([entry]))
    x, y = real_frames(model, tmp_path, FrontEndConfig().to_dict(), 30)
    assert x.shape == (30, TINY_STAGE2["d_model"]) and y.shape == (30, 2)
    assert y[:, 0].nonzero().flatten().tolist() == [6, 7, 8]
    assert y[:, 1].nonzero().flatten().tolist() == [9, 10, 11, 12, 13, 14]
    (tmp_path / "manifest.json").write_text("[]")
    with pytest.raises(ValueError, match="no recordings"):
        real_frames(model, tmp_path, FrontEndConfig().to_dict(), 30)
