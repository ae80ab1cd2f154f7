"""The log-mel front end of the default speech encoder.

This is re-implemented in Rust (the ``facetalk`` crate), so every step is specified here exactly and
computed in float64 (the result is cast to float32 once, at the end); the Rust port does the same
arithmetic in f64 and agrees to float32 rounding.

Input: mono float32 samples ``x[0..N)`` at 16 kHz (no pre-emphasis, no dither, no DC removal).

1. Framing, **no padding** (no centre padding): frame ``k`` is ``x[160k .. 160k + 400)``;
   ``M = 1 + (N − 400) // 160`` frames when ``N ≥ 400``, else 0. Frame ``k`` is centred on
   sample ``160k + 200`` (time ``0.01k + 0.0125`` s).
2. Window: periodic Hann of 400 samples, ``w[n] = 0.5 − 0.5·cos(2πn / 400)``.
3. Power spectrum: ``P[k, b] = |Σ_n x[160k + n]·w[n]·e^(−2πi·b·n/400)|²`` for ``b = 0..200``
   (a 400-point real DFT, 201 bins, no zero padding, no scaling).
4. Mel filterbank (HTK mel scale, unnormalised triangles of peak 1, 80 filters, 0–8000 Hz):
   ``mel(f) = 2595·log10(1 + f/700)``; ``82`` points ``m_j`` equally spaced in mel from ``mel(0)`` to
   ``mel(8000)``, ``f_j = 700·(10^(m_j/2595) − 1)``; bin ``b`` has frequency ``f_b = 40·b`` Hz;
   ``W[m, b] = max(0, min((f_b − f_m)/(f_{m+1} − f_m), (f_{m+2} − f_b)/(f_{m+2} − f_{m+1})))``.
   ``E[k, m] = Σ_b W[m, b]·P[k, b]``.
5. Log with a floor: ``L[k, m] = ln(max(E[k, m], 1e-10))``.
6. Normalisation per mel bin over time, one of
   - ``"utterance"`` (the default): ``μ_m`` and population variance ``σ²_m`` of ``L[:, m]`` over the
     utterance's ``M`` frames, ``y = (L − μ) / sqrt(σ² + 1e-5)``. Needs the whole utterance, so a
     streaming runtime cannot reproduce it exactly before the end.
   - ``"causal"``: running statistics with a prior of ``n0`` frames (training-set statistics
     ``prior_mean``, ``prior_var``): at frame ``t``, ``n = n0 + t + 1``,
     ``μ_t = (n0·prior_mean + Σ_{k≤t} L_k) / n``,
     ``σ²_t = max(0, (n0·(prior_var + prior_mean²) + Σ_{k≤t} L_k²) / n − μ_t²)``,
     ``y_t = (L_t − μ_t) / sqrt(σ²_t + 1e-5)``. Sums accumulate in order, in f64. Frame ``t`` depends
     on audio up to frame ``t`` only, so streaming equals offline exactly.
   - ``"none"``: ``y = L``.

The speech encoder then reads these frames at 100 Hz and aligns them with the motion frames (see
``models.speech_encoder.FrameGather``). Motion frames for ``N`` samples: ``T = N·fps // 16000``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch

SAMPLE_RATE = 16000
WIN_LENGTH = 400  # 25 ms
HOP_LENGTH = 160  # 10 ms
N_FFT = 400  # no zero padding: 201 bins of 40 Hz
N_MELS = 80
F_MIN = 0.0
F_MAX = 8000.0
LOG_FLOOR = 1e-10
NORM_EPS = 1e-5
FEATURE_RATE = SAMPLE_RATE // HOP_LENGTH  # 100 frames per second


@dataclass
class FrontEndConfig:
    """Parameters of the front end, as written to the exported JSON (``frontend``)."""

    type: str = "log_mel"
    sample_rate: int = SAMPLE_RATE
    win_length: int = WIN_LENGTH
    hop_length: int = HOP_LENGTH
    n_fft: int = N_FFT
    n_mels: int = N_MELS
    f_min: float = F_MIN
    f_max: float = F_MAX
    window: str = "hann_periodic"
    mel_scale: str = "htk"
    mel_norm: str = "none"
    center: bool = False
    log: str = "ln"
    log_floor: float = LOG_FLOOR
    normalization: str = "utterance"  # utterance | causal | none
    norm_eps: float = NORM_EPS
    prior_frames: float = 100.0  # n0 of the causal mode
    prior_mean: list = field(default_factory=list)  # [n_mels] or empty (zeros)
    prior_var: list = field(default_factory=list)  # [n_mels] or empty (ones)
    whisper: dict = field(default_factory=dict)  # type "whisper": whisper.WhisperConfig fields

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def feature_rate(self) -> int:
        """Feature frames per second."""
        if self.type == "whisper":
            from .whisper import FEATURE_RATE as WHISPER_RATE

            return WHISPER_RATE
        return self.sample_rate // self.hop_length


def num_frames(num_samples: int, cfg: FrontEndConfig | None = None) -> int:
    """Number of feature frames for ``num_samples`` samples (no padding)."""
    cfg = cfg or FrontEndConfig()
    if num_samples < cfg.win_length:
        return 0
    return 1 + (num_samples - cfg.win_length) // cfg.hop_length


def num_motion_frames(num_samples: int, fps: int, sample_rate: int = SAMPLE_RATE) -> int:
    """Motion frames the model produces for ``num_samples`` samples: ``N·fps // sample_rate``."""
    return (num_samples * fps) // sample_rate


def hann_window(length: int = WIN_LENGTH) -> torch.Tensor:
    """Periodic Hann window, float64."""
    n = torch.arange(length, dtype=torch.float64)
    return 0.5 - 0.5 * torch.cos(2.0 * math.pi * n / length)


def hz_to_mel(f):
    return 2595.0 * math.log10(1.0 + f / 700.0)


def mel_to_hz(m):
    return 700.0 * (10.0 ** (m / 2595.0) - 1.0)


def mel_filterbank(cfg: FrontEndConfig | None = None) -> torch.Tensor:
    """HTK-scale triangular filters of peak 1, ``[n_mels, n_fft // 2 + 1]``, float64."""
    cfg = cfg or FrontEndConfig()
    assert cfg.mel_scale == "htk" and cfg.mel_norm == "none"
    lo, hi = hz_to_mel(cfg.f_min), hz_to_mel(cfg.f_max)
    pts = torch.tensor(
        [mel_to_hz(lo + j * (hi - lo) / (cfg.n_mels + 1)) for j in range(cfg.n_mels + 2)],
        dtype=torch.float64,
    )
    n_bins = cfg.n_fft // 2 + 1
    freqs = torch.arange(n_bins, dtype=torch.float64) * cfg.sample_rate / cfg.n_fft
    left, centre, right = pts[:-2, None], pts[1:-1, None], pts[2:, None]
    rising = (freqs[None, :] - left) / (centre - left)
    falling = (right - freqs[None, :]) / (right - centre)
    return torch.clamp(torch.minimum(rising, falling), min=0.0)


def power_spectrum(samples: torch.Tensor, cfg: FrontEndConfig | None = None) -> torch.Tensor:
    """``[M, n_fft // 2 + 1]`` power spectrum (float64) of 1-D ``samples``; steps 1–3 above."""
    cfg = cfg or FrontEndConfig()
    assert cfg.n_fft == cfg.win_length and not cfg.center
    x = samples.to(torch.float64).reshape(-1)
    m = num_frames(x.numel(), cfg)
    if m == 0:
        return torch.zeros(0, cfg.n_fft // 2 + 1, dtype=torch.float64)
    spec = torch.stft(
        x,
        n_fft=cfg.n_fft,
        hop_length=cfg.hop_length,
        win_length=cfg.win_length,
        window=hann_window(cfg.win_length),
        center=False,
        return_complex=True,
    )  # [bins, M]
    return (spec.real.square() + spec.imag.square()).transpose(0, 1)


def log_mel(samples: torch.Tensor, cfg: FrontEndConfig | None = None) -> torch.Tensor:
    """Un-normalised log-mel ``[M, n_mels]``, float64; steps 1–5."""
    cfg = cfg or FrontEndConfig()
    energy = power_spectrum(samples, cfg) @ mel_filterbank(cfg).transpose(0, 1)
    return torch.log(torch.clamp(energy, min=cfg.log_floor))


def normalize(logmel: torch.Tensor, cfg: FrontEndConfig | None = None) -> torch.Tensor:
    """Step 6 on a ``[M, n_mels]`` log-mel (float64 in, float64 out)."""
    cfg = cfg or FrontEndConfig()
    x = logmel.to(torch.float64)
    if cfg.normalization == "none" or x.shape[0] == 0:
        return x.clone()
    if cfg.normalization == "utterance":
        mean = x.mean(dim=0, keepdim=True)
        var = (x - mean).square().mean(dim=0, keepdim=True)
        return (x - mean) / torch.sqrt(var + cfg.norm_eps)
    if cfg.normalization == "causal":
        n_mels = x.shape[1]
        mu0 = torch.tensor(cfg.prior_mean or [0.0] * n_mels, dtype=torch.float64)
        var0 = torch.tensor(cfg.prior_var or [1.0] * n_mels, dtype=torch.float64)
        n0 = float(cfg.prior_frames)
        count = n0 + torch.arange(1, x.shape[0] + 1, dtype=torch.float64)[:, None]
        s1 = n0 * mu0 + torch.cumsum(x, dim=0)
        s2 = n0 * (var0 + mu0.square()) + torch.cumsum(x.square(), dim=0)
        mean = s1 / count
        var = torch.clamp(s2 / count - mean.square(), min=0.0)
        return (x - mean) / torch.sqrt(var + cfg.norm_eps)
    raise ValueError(f"unknown normalization {cfg.normalization!r}")


def features(samples, cfg: FrontEndConfig | None = None, phase: int = 0) -> torch.Tensor:
    """The front end's output: normalised log-mel ``[M, n_mels]``, float32; for ``type =
    "whisper"`` the frozen Whisper encoder's hidden states at 50 Hz (``whisper.py``; ``phase``:
    its positional phase, drawn per utterance in training)."""
    cfg = cfg or FrontEndConfig()
    samples = torch.as_tensor(samples)
    if cfg.type == "whisper":
        from . import whisper

        encoder = whisper.cached_encoder(whisper.WhisperConfig(**cfg.whisper))
        return encoder.features(samples.to(torch.float32), cfg.normalization, phase)
    return normalize(log_mel(samples, cfg), cfg).to(torch.float32)


def fit_causal_prior(logmels, cfg: FrontEndConfig) -> FrontEndConfig:
    """Sets ``prior_mean``/``prior_var`` of ``cfg`` from un-normalised log-mels (a training set)."""
    total = torch.cat([torch.as_tensor(m, dtype=torch.float64) for m in logmels], dim=0)
    cfg.prior_mean = total.mean(dim=0).tolist()
    cfg.prior_var = total.var(dim=0, unbiased=False).tolist()
    return cfg
