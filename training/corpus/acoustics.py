"""Frame-level acoustics used by the checks: energy, voicing, F0 and voiced-energy onsets."""

from __future__ import annotations

import numpy as np

HOP = 0.005  # s
WIN = 0.030  # s
F0_MIN, F0_MAX = 60.0, 400.0


def frames(x: np.ndarray, rate: int) -> np.ndarray:
    """(n_frames, win) windows centred at k * HOP."""
    hop, win = int(round(HOP * rate)), int(round(WIN * rate))
    pad = np.concatenate([np.zeros(win // 2, np.float32), x, np.zeros(win, np.float32)])
    n = len(x) // hop + 1
    idx = np.arange(win)[None, :] + hop * np.arange(n)[:, None]
    return pad[idx]


def analyse(x: np.ndarray, rate: int) -> dict[str, np.ndarray]:
    """Per-frame log energy (dB), periodicity (normalised autocorrelation peak in the F0 range)
    and F0 (Hz, 0 where unvoiced)."""
    fr = frames(x, rate).astype(np.float64)
    fr = fr - fr.mean(1, keepdims=True)
    energy = 10 * np.log10((fr ** 2).mean(1) + 1e-10)
    w = fr * np.hanning(fr.shape[1])[None, :]
    nfft = 1 << int(np.ceil(np.log2(2 * fr.shape[1])))
    spec = np.fft.rfft(w, nfft)
    ac = np.fft.irfft(np.abs(spec) ** 2, nfft)[:, :fr.shape[1]]
    # correct for the window's own autocorrelation (Boersma 1993)
    wac = np.fft.irfft(np.abs(np.fft.rfft(np.hanning(fr.shape[1]), nfft)) ** 2, nfft)[:fr.shape[1]]
    ac = ac / np.maximum(ac[:, :1], 1e-12) / np.maximum(wac / wac[0], 1e-3)[None, :]
    lo, hi = int(rate / F0_MAX), min(int(rate / F0_MIN), fr.shape[1] - 1)
    seg = np.minimum(ac[:, lo:hi], 1.0)
    peak = seg.max(1)
    # the shortest lag within 10 % of the best peak: avoids octave-down errors
    lag = (seg >= 0.9 * peak[:, None]).argmax(1) + lo
    f0 = np.where(peak > 0.45, rate / lag, 0.0)
    # energy of the voicing band (80-900 Hz)
    freqs = np.fft.rfftfreq(nfft, 1 / rate)
    band = (freqs >= 80) & (freqs <= 900)
    low = 10 * np.log10((np.abs(spec[:, band]) ** 2).sum(1) / nfft + 1e-10)
    return {"energy": energy, "low": low, "periodicity": peak, "f0": f0}


def rise_near(low: np.ndarray, t0: float, window: float = 0.1, min_rise_db: float = 12.0) -> float | None:
    """The voicing-band energy onset nearest ``t0``: within ``t0 +- window``, the upward
    crossing of a threshold halfway between the lowest and highest band energy, but no lower
    than 15 dB under the highest (so a stop burst or aspiration before the vowel does not count
    as its onset). The band energy is floored 45 dB under the utterance's loud frames, so
    digital silence does not stretch the range. None if the energy rises by less than
    ``min_rise_db``: no clear onset."""
    low = np.maximum(low, np.percentile(low, 95) - 45.0)
    a = max(0, int(round((t0 - window) / HOP)))
    b = min(len(low), int(round((t0 + window) / HOP)) + 1)
    w = low[a:b]
    if len(w) < 3 or w.max() - w.min() < min_rise_db:
        return None
    thr = max((w.max() + w.min()) / 2, w.max() - 15.0)
    ups = np.nonzero((w[:-1] < thr) & (w[1:] >= thr))[0]
    if not len(ups):
        return None
    # interpolate the crossing between frames
    times = []
    for k in ups:
        frac = (thr - w[k]) / (w[k + 1] - w[k])
        times.append((a + k + frac) * HOP)
    times = np.array(times)
    return float(times[np.argmin(np.abs(times - t0))])


def mean_f0(x: np.ndarray, rate: int) -> float:
    a = analyse(x, rate)
    f = a["f0"][(a["f0"] > 0) & (a["energy"] > np.percentile(a["energy"], 95) - 25)]
    return float(np.median(f)) if len(f) else 0.0
