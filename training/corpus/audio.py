"""WAV I/O (16-bit PCM, stdlib ``wave``) and sox-based resampling."""

from __future__ import annotations

import shutil
import subprocess
import wave
from pathlib import Path

import numpy as np

RATE = 16000


def read_wav(path: Path) -> tuple[np.ndarray, int]:
    """Mono float32 samples in [-1, 1] and the sample rate (channels averaged)."""
    with wave.open(str(path), "rb") as w:
        n, ch, width, rate = w.getnframes(), w.getnchannels(), w.getsampwidth(), w.getframerate()
        raw = w.readframes(n)
    if width != 2:
        raise ValueError(f"{path}: only 16-bit PCM is read")
    x = np.frombuffer(raw, "<i2").astype(np.float32) / 32768.0
    if ch > 1:
        x = x.reshape(-1, ch).mean(1)
    return x, rate


def write_wav(path: Path, x: np.ndarray, rate: int = RATE) -> None:
    """16-bit mono PCM; samples clipped to [-1, 1]."""
    pcm = np.round(np.clip(x, -1.0, 32767 / 32768) * 32768.0).astype("<i2")
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm.tobytes())


def sox_bin() -> str:
    b = shutil.which("sox")
    if not b:
        raise RuntimeError("sox is not installed (apt-get install sox)")
    return b


def sox(inp: Path, out: Path, effects: list[str], rate: int | None = RATE) -> None:
    """``sox inp [-r rate -c 1 -b 16] out effects...`` (output 16-bit mono)."""
    cmd = [sox_bin(), "-q", "-D", str(inp), "-b", "16", "-c", "1"]
    if rate:
        cmd += ["-r", str(rate)]
    cmd += [str(out)] + effects
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"sox failed: {' '.join(cmd)}\n{r.stderr}")


def to_16k(x: np.ndarray, rate: int, tmpdir: Path, key: str = "rs") -> np.ndarray:
    """Resample to 16 kHz with sox's high-quality resampler; the length is exactly
    round(len * 16000 / rate) samples so timings carry over unchanged."""
    target = int(round(len(x) * RATE / rate))
    if rate != RATE:
        a, b = tmpdir / f"{key}_in.wav", tmpdir / f"{key}_out.wav"
        write_wav(a, x, rate)
        sox(a, b, ["rate", "-v", str(RATE)])
        x, _ = read_wav(b)
        a.unlink(missing_ok=True)
        b.unlink(missing_ok=True)
    return fit_length(x, target)


def fit_length(x: np.ndarray, n: int) -> np.ndarray:
    if len(x) >= n:
        return x[:n].astype(np.float32)
    return np.concatenate([x, np.zeros(n - len(x), np.float32)]).astype(np.float32)


def pitch_shift(x: np.ndarray, semitones: float, tmpdir: Path, key: str = "ps") -> np.ndarray:
    """sox ``pitch`` (the duration is kept, the length fixed to the input's). sox's pitch
    shifter moves the signal by about -3 ms per semitone (measured on voicing onsets); that is
    undone so the phone timings still hold."""
    a, b = tmpdir / f"{key}_pin.wav", tmpdir / f"{key}_pout.wav"
    write_wav(a, x)
    sox(a, b, ["pitch", f"{100 * semitones:.1f}"])
    y, _ = read_wav(b)
    a.unlink(missing_ok=True)
    b.unlink(missing_ok=True)
    lag = int(round(PITCH_LAG_PER_SEMITONE * semitones * RATE))
    if lag > 0:
        y = np.concatenate([np.zeros(lag, np.float32), y])
    elif lag < 0:
        y = y[-lag:]
    return fit_length(y, len(x))


PITCH_LAG_PER_SEMITONE = 0.003  # s
