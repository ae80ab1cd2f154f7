"""Audio augmentation with sox: tempo (timings rescaled exactly), pitch shift (timing kept),
reverb, band-limiting / telephone, additive noise at a set SNR, gain.

An augmentation is a list of steps, each a dict with ``type`` and its parameters, applied in the
order tempo, pitch, reverb, band, noise, gain. It is recorded verbatim in the manifest.
"""

from __future__ import annotations

import random
import subprocess
from pathlib import Path

import numpy as np

from .arpabet import Segment, scale
from .audio import RATE, fit_length, pitch_shift, read_wav, sox, sox_bin, write_wav

ORDER = ("tempo", "pitch", "reverb", "band", "noise", "gain")
# Probability that an utterance gets each step (independently); about a third stay clean.
PROBS = {"tempo": 0.3, "pitch": 0.25, "reverb": 0.25, "band": 0.2, "noise": 0.35, "gain": 0.3}


def draw(rng: random.Random, probs: dict[str, float] = PROBS) -> list[dict]:
    """A random augmentation chain."""
    steps = []
    for t in ORDER:
        if rng.random() >= probs.get(t, 0.0):
            continue
        if t == "tempo":
            steps.append({"type": "tempo", "factor": round(rng.uniform(0.85, 1.15), 4)})
        elif t == "pitch":
            steps.append({"type": "pitch", "semitones": round(rng.uniform(-4.0, 4.0), 3)})
        elif t == "reverb":
            steps.append({"type": "reverb", "reverberance": round(rng.uniform(10, 70)),
                          "damping": round(rng.uniform(20, 80)), "room_scale": round(rng.uniform(20, 100))})
        elif t == "band":
            if rng.random() < 0.5:
                steps.append({"type": "band", "kind": "telephone"})
            else:
                steps.append({"type": "band", "kind": "bandpass", "low_hz": round(rng.uniform(80, 400)),
                              "high_hz": round(rng.uniform(3000, 7000))})
        elif t == "noise":
            steps.append({"type": "noise", "snr_db": round(rng.uniform(5.0, 40.0), 2),
                          "color": rng.choice(["white", "pink", "brown"]), "seed": rng.randrange(1 << 30)})
        elif t == "gain":
            steps.append({"type": "gain", "db": round(rng.uniform(-12.0, 4.0), 2)})
    return steps


def sox_effects(step: dict) -> list[str]:
    """The sox effect arguments of one step (noise and gain are done in numpy)."""
    t = step["type"]
    if t == "tempo":
        return ["tempo", "-s", f"{step['factor']:.4f}"]
    if t == "pitch":
        return ["pitch", f"{100 * step['semitones']:.1f}"]
    if t == "reverb":
        return ["reverb", str(step["reverberance"]), str(step["damping"]), str(step["room_scale"])]
    if t == "band":
        if step["kind"] == "telephone":
            return []  # handled by telephone()
        return ["sinc", f"{step['low_hz']}-{step['high_hz']}"]
    raise ValueError(t)


def telephone(x: np.ndarray, tmp: Path, key: str) -> np.ndarray:
    """300-3400 Hz, 8 kHz mu-law round trip, back at 16 kHz."""
    a, b, c = tmp / f"{key}_t0.wav", tmp / f"{key}_t1.wav", tmp / f"{key}_t2.wav"
    write_wav(a, x)
    r = subprocess.run([sox_bin(), "-q", "-D", str(a), "-r", "8000", "-e", "u-law", "-c", "1", str(b),
                        "sinc", "300-3400"], capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(r.stderr)
    sox(b, c, [], rate=RATE)
    y, _ = read_wav(c)
    for p in (a, b, c):
        p.unlink(missing_ok=True)
    return fit_length(y, len(x))


def speech_power(x: np.ndarray) -> float:
    """Mean power over the louder half of 20 ms frames (the speech, not the pauses)."""
    n = len(x) // 320
    if n < 2:
        return float(np.mean(x ** 2) + 1e-12)
    p = (x[: n * 320].reshape(n, 320) ** 2).mean(1)
    return float(np.mean(np.sort(p)[n // 2:]) + 1e-12)


def coloured_noise(n: int, color: str, rng: np.random.Generator) -> np.ndarray:
    w = rng.standard_normal(n)
    if color == "white":
        return w
    spec = np.fft.rfft(w)
    f = np.fft.rfftfreq(n, 1 / RATE)
    f[0] = f[1] if n > 1 else 1.0
    spec = spec / (np.sqrt(f) if color == "pink" else f)
    y = np.fft.irfft(spec, n)
    return y / (y.std() + 1e-12)


def apply(x: np.ndarray, segs: list[Segment], steps: list[dict], tmp: Path, key: str = "aug"
          ) -> tuple[np.ndarray, list[Segment]]:
    """Apply an augmentation chain to 16 kHz audio and its segments."""
    steps = sorted(steps, key=lambda s: ORDER.index(s["type"]))
    for step in steps:
        t = step["type"]
        if t == "pitch":
            x = pitch_shift(x, step["semitones"], tmp, key)
        elif t in ("tempo", "reverb") or (t == "band" and step["kind"] != "telephone"):
            a, b = tmp / f"{key}_a.wav", tmp / f"{key}_b.wav"
            write_wav(a, x)
            sox(a, b, sox_effects(step))
            y, _ = read_wav(b)
            a.unlink(missing_ok=True)
            b.unlink(missing_ok=True)
            if t == "tempo":
                # time-stretch by 1/factor: the length and every boundary scale exactly
                n = int(round(len(x) / step["factor"]))
                segs = scale(segs, n / len(x))
                x = fit_length(y, n)
            else:
                x = fit_length(y, len(x))
        elif t == "band":
            x = telephone(x, tmp, key)
        elif t == "noise":
            rng = np.random.default_rng(step["seed"])
            noise = coloured_noise(len(x), step["color"], rng)
            p_sig = speech_power(x)
            gain = np.sqrt(p_sig / (10 ** (step["snr_db"] / 10)) / (np.mean(noise ** 2) + 1e-12))
            x = (x + gain * noise).astype(np.float32)
        elif t == "gain":
            x = x * 10 ** (step["db"] / 20)
        peak = float(np.abs(x).max()) if len(x) else 0.0
        if peak > 0.99:  # keep within range without clipping
            x = x * (0.99 / peak)
    return x.astype(np.float32), segs
