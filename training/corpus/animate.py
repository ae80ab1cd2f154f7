"""The phone animator, through its CLI only:

    facetalk animate [WAV] --phones TIMINGS.tsv -o OUT.json --fps 30 --style STYLE --seed N

OUT.json is ``{"fps": 30, "names": [52 ARKit names], "frames": [[52 weights], ...]}``. The binary
is ``--facetalk-bin``, else ``$FACETALK_BIN``, else ``target/release/facetalk`` or
``target/debug/facetalk`` of this repository, else ``facetalk`` on PATH.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from .arpabet import Segment, write_tsv

REPO = Path(__file__).resolve().parents[2]
BUILD_HINT = ("build it with `cargo build --release -p facetalk-cli` (gives target/release/facetalk) "
              "or pass --facetalk-bin / set FACETALK_BIN")


class AnimatorMissing(RuntimeError):
    pass


def find_binary(explicit: str | os.PathLike | None = None) -> Path:
    """The facetalk binary, or AnimatorMissing with how to get it."""
    cands = []
    if explicit:
        cands.append(Path(explicit))
    if os.environ.get("FACETALK_BIN"):
        cands.append(Path(os.environ["FACETALK_BIN"]))
    cands += [REPO / "target/release/facetalk", REPO / "target/debug/facetalk"]
    on_path = shutil.which("facetalk")
    if on_path:
        cands.append(Path(on_path))
    for c in cands:
        if c.is_file() and os.access(c, os.X_OK):
            return c
        if explicit and c == Path(explicit):
            raise AnimatorMissing(f"--facetalk-bin {explicit}: not an executable file; {BUILD_HINT}")
    raise AnimatorMissing(f"the facetalk animator binary was not found; {BUILD_HINT}")


def animate(segs: list[Segment], out_dir: Path, key: str, *, binary: Path, fps: int = 30,
            style: str = "neutral", seed: int = 0, audio: Path | None = None,
            names: list[str] | None = None, keep: bool = False) -> tuple[np.ndarray, list[str]]:
    """Run ``facetalk animate`` on the segments; (T, 52) float32 weights and their names. When
    ``names`` is given the columns are reordered to it (by name)."""
    tsv, out = out_dir / f"{key}.tsv", out_dir / f"{key}.json"
    write_tsv(tsv, segs)
    cmd = [str(binary), "animate", "--phones", str(tsv), "-o", str(out), "--fps", str(fps),
           "--style", str(style), "--seed", str(seed)]
    if audio is not None:
        cmd.insert(2, str(audio))
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not out.exists():
        raise RuntimeError(f"facetalk animate failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr[-3000:]}")
    motion, got = parse_motion(out.read_text(), fps)
    if not keep:
        tsv.unlink(missing_ok=True)
        out.unlink(missing_ok=True)
    if names is not None and got != names:
        idx = [got.index(n) for n in names]
        motion = motion[:, idx]
        got = list(names)
    return motion, got


def parse_motion(text: str, fps: int | None = None) -> tuple[np.ndarray, list[str]]:
    """The project's motion JSON -> ((T, 52) float32, names)."""
    d = json.loads(text)
    if fps is not None and abs(float(d["fps"]) - fps) > 1e-6:
        raise ValueError(f"motion at {d['fps']} fps, expected {fps}")
    names = list(d["names"])
    frames = np.asarray(d["frames"], dtype=np.float32).reshape(-1, len(names))
    return frames, names
