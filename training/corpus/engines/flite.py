"""flite (CMU): voices kal, kal16 (diphone), awb, rms, slt (clustergen). Timings from ``-psdur``."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from ..arpabet import Segment, tidy
from ..audio import pitch_shift, read_wav, to_16k
from . import EngineMissing, Job, Result
from .festvox_phones import segments_from_ends

# The voices' default median F0 (Hz), measured on their output (acoustics.mean_f0); pitch
# shifts are relative to it. rms ignores the F0 target: its pitch is shifted with sox instead.
BASE_F0 = {"kal": 99.0, "kal16": 100.0, "awb": 109.0, "rms": 102.0, "slt": 168.0}
NATIVE_PITCH = {"kal", "kal16", "awb", "slt"}
BASE_F0_STD = {"kal": 15.0, "kal16": 15.0, "awb": 15.0, "rms": 14.0, "slt": 20.0}


def available() -> bool:
    return shutil.which("flite") is not None


def parse_psdur(text: str) -> list[tuple[str, float]]:
    """``flite -psdur`` output (``phone:end phone:end ...``, any whitespace) -> (phone, end)."""
    pairs = []
    for tok in text.split():
        if ":" not in tok:
            continue
        phone, end = tok.rsplit(":", 1)
        try:
            pairs.append((phone, float(end)))
        except ValueError:
            continue
    return pairs


def command(job: Job, wav: Path) -> list[str]:
    f0 = BASE_F0.get(job.voice, 110.0) * 2 ** (job.semitones / 12)
    std = BASE_F0_STD.get(job.voice, 15.0) * job.pitch_range * 2 ** (job.semitones / 12)
    return ["flite", "-voice", job.voice,
            "--setf", f"duration_stretch={job.stretch:.4f}",
            "--setf", f"int_f0_target_mean={f0:.2f}",
            "--setf", f"int_f0_target_stddev={std:.2f}",
            "-t", job.text, "-psdur", "-o", str(wav)]


def synthesize(jobs: list[Job], workdir: Path) -> list[Result]:
    if not available():
        raise EngineMissing("flite is not installed (apt-get install flite)")
    results = []
    for job in jobs:
        wav = workdir / f"{job.key or 'flite'}.wav"
        r = subprocess.run(command(job, wav), capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"flite failed: {r.stderr}")
        x, rate = read_wav(wav)
        wav.unlink(missing_ok=True)
        audio = to_16k(x, rate, workdir, job.key or "flite")
        if job.voice not in NATIVE_PITCH and abs(job.semitones) > 0.05:
            audio = pitch_shift(audio, job.semitones, workdir, job.key or "flite")
        segs = tidy(segments_from_ends(parse_psdur(r.stdout)), len(audio) / 16000)
        results.append(Result(audio, segs, r.stdout.strip()))
    return results


__all__ = ["synthesize", "parse_psdur", "available", "Segment"]
