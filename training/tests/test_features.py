import math

import pytest
import torch

from facetalk_train import features as fe


def test_frame_count_and_shape():
    for n in (399, 400, 559, 560, 16000, 16001):
        x = torch.randn(n)
        expected = 0 if n < 400 else 1 + (n - 400) // 160
        assert fe.num_frames(n) == expected
        assert fe.features(x).shape == (expected, 80)
    assert fe.num_motion_frames(16000, 30) == 30 and fe.num_motion_frames(16533, 30) == 30


def test_power_spectrum_is_the_specified_dft():
    x = torch.randn(1000, dtype=torch.float64)
    p = fe.power_spectrum(x)
    k = 2
    frame = x[160 * k : 160 * k + 400] * fe.hann_window()
    n = torch.arange(400, dtype=torch.float64)
    for b in (0, 1, 57, 200):
        re = (frame * torch.cos(2 * math.pi * b * n / 400)).sum()
        im = -(frame * torch.sin(2 * math.pi * b * n / 400)).sum()
        assert torch.isclose(p[k, b], re**2 + im**2, rtol=1e-10)


def test_mel_filterbank():
    w = fe.mel_filterbank()
    assert w.shape == (80, 201)
    assert (w >= 0).all() and (w <= 1).all()
    assert (w.sum(1) > 0).all(), "every filter covers at least one bin"
    peaks = w.argmax(1)
    assert (peaks[1:] >= peaks[:-1]).all()
    assert fe.hz_to_mel(700.0) == pytest.approx(2595 * math.log10(2))


def test_utterance_normalisation():
    x = 0.1 * torch.randn(8000) * torch.linspace(0, 1, 8000)
    y = fe.features(x)
    assert y.dtype == torch.float32
    y = y.double()
    assert torch.allclose(y.mean(0), torch.zeros(80, dtype=torch.float64), atol=1e-5)
    var = y.var(0, unbiased=False)
    raw_var = fe.log_mel(x).var(0, unbiased=False)
    assert torch.allclose(var, raw_var / (raw_var + 1e-5), atol=1e-4)


def test_log_floor_on_silence():
    y = fe.log_mel(torch.zeros(1600))
    assert torch.all(y == math.log(1e-10))
    assert torch.isfinite(fe.features(torch.zeros(1600))).all()


def test_causal_normalisation_is_prefix_exact():
    cfg = fe.FrontEndConfig(normalization="causal", prior_mean=[-5.0] * 80, prior_var=[3.0] * 80)
    x = torch.randn(16000) * 0.1
    full = fe.features(x, cfg)
    prefix = fe.features(x[:8000], cfg)
    assert torch.equal(full[: prefix.shape[0]], prefix)
    utt = fe.features(x[:8000])
    assert not torch.allclose(utt, fe.features(x)[: utt.shape[0]])  # the utterance mode is not
