"""The corpus on disk (VOCASET-like), and how to read it back.

    OUT/
      wav/<speaker>_<seq>.wav            16 kHz mono 16-bit PCM
      motion/<speaker>_<seq>.npy         (T, 52) float32 ARKit weights at 30 fps (names in meta.json)
      vertices_npy/<speaker>_<seq>.npy   (T, V*3) default-head positions (float32, or float16)
      phones/<speaker>_<seq>.tsv         the engine's phone timings as given to the animator
      templates.npy                      (V, 3) float32 neutral default head (one for all speakers)
      rig.npz, regions.json              the default head's rig (neutral, deltas [52, V, 3], names)
                                         and vertex regions, for evaluation
      manifest.jsonl                     one JSON object an utterance (see MANIFEST_FIELDS)
      splits.json                        {"train": [ids], "val": [...], "test": [...], "test_voices": [...]}
      meta.json                          fps, blendshape names, vertex count, voices, styles, held-out sets
      stats.json                         corpus statistics (training.corpus.stats)

``<speaker>`` is ``<voice>__<style>``; an utterance id is ``<speaker>_<seq>`` (seq: 4 digits).
Motion frame k is the face at k / 30 s; the animator gives ceil(duration * 30) + 1 frames (the
last at or just past the end of the audio).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .arpabet import from_json
from .audio import read_wav

MANIFEST_FIELDS = (
    "id", "speaker", "voice", "engine", "engine_voice", "voice_kind", "style", "sentence_id",
    "source", "text", "split", "duration_s", "frames", "fps", "synthesis", "augmentation",
    "phones", "n_phones", "seed", "onsets", "checks",
)
SPLITS = ("train", "val", "test", "test_voices")


def utt_id(speaker: str, seq: int) -> str:
    return f"{speaker}_{seq:04d}"


def dirs(out: Path) -> dict[str, Path]:
    d = {k: out / k for k in ("wav", "motion", "vertices_npy", "phones")}
    for p in d.values():
        p.mkdir(parents=True, exist_ok=True)
    return d


def read_manifest(out: Path) -> list[dict]:
    rows = []
    with open(out / "manifest.jsonl", encoding="utf-8") as f:
        for line in f:
            if line.strip():
                rows.append(json.loads(line))
    return rows


def write_manifest(out: Path, rows: list[dict]) -> None:
    with open(out / "manifest.jsonl", "w", encoding="utf-8") as f:
        for r in sorted(rows, key=lambda r: r["id"]):
            f.write(json.dumps({k: r[k] for k in MANIFEST_FIELDS if k in r}, ensure_ascii=False) + "\n")


def write_splits(out: Path, rows: list[dict]) -> dict[str, list[str]]:
    splits = {s: sorted(r["id"] for r in rows if r["split"] == s) for s in SPLITS}
    (out / "splits.json").write_text(json.dumps(splits, indent=1) + "\n")
    return splits


class Corpus:
    """Read access: ``Corpus(path)[id]`` -> dict with audio, motion, vertices (if stored), phones."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.rows = {r["id"]: r for r in read_manifest(self.root)}
        self.meta = json.loads((self.root / "meta.json").read_text())
        sp = self.root / "splits.json"
        self.splits = json.loads(sp.read_text()) if sp.exists() else {}

    def ids(self, split: str | None = None) -> list[str]:
        return list(self.splits[split]) if split else sorted(self.rows)

    def template(self) -> np.ndarray:
        return np.load(self.root / "templates.npy")

    def __getitem__(self, uid: str) -> dict:
        r = dict(self.rows[uid])
        r["audio"], r["rate"] = read_wav(self.root / "wav" / f"{uid}.wav")
        m = self.root / "motion" / f"{uid}.npy"
        r["motion"] = np.load(m) if m.exists() else None
        v = self.root / "vertices_npy" / f"{uid}.npy"
        r["vertices"] = np.load(v) if v.exists() else None
        r["segments"] = from_json(r["phones"])
        return r
