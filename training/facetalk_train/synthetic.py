"""Small synthetic corpora with a learnable audio → motion relation, for tests and smoke runs.

Each utterance is a sequence of "phones" (3–9 frames each) drawn from a few classes; class 0 is
silence, the others are tones of their own pitch. The ARKit motion follows a per-class target
pose (class 1 closes the lips like a bilabial), smoothed over time and scaled by the speaker's
style. Vertices come from a random linear rig (``neutral + weights·deltas``), whose lip and
upper-face vertex sets are written in ``regions.json`` and the rig itself in ``rig.npz``.

``make_corpus(root, layout="facetalk")`` writes the issue-3 layout (manifest with split fields and
``splits/*.txt``); ``layout="vocaset"`` writes the VOCASET layout (22.05 kHz WAVs, vertices at
60 fps, ``templates.pkl``) — never real VOCASET data.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np

from .arkit import ARKIT_NAMES
from .data import VOCASET_TEST, VOCASET_TRAIN, VOCASET_VAL, write_wav

N_CLASSES = 6
JAW, CLOSE, PRESS_L, PRESS_R, FUNNEL, PUCKER, STRETCH_L, STRETCH_R, BLINK_L, BLINK_R, BROW = (
    ARKIT_NAMES.index(n) for n in (
        "jawOpen", "mouthClose", "mouthPressLeft", "mouthPressRight", "mouthFunnel", "mouthPucker",
        "mouthStretchLeft", "mouthStretchRight", "eyeBlinkLeft", "eyeBlinkRight", "browInnerUp",
    )
)


def class_poses() -> np.ndarray:
    p = np.zeros((N_CLASSES, 52), dtype=np.float32)
    p[1, CLOSE] = 1.0  # bilabial: lips shut
    p[1, [PRESS_L, PRESS_R]] = 0.8
    p[2, JAW] = 0.7  # open vowel
    p[3, [FUNNEL, PUCKER]] = 0.6
    p[3, JAW] = 0.3
    p[4, [STRETCH_L, STRETCH_R]] = 0.6
    p[4, JAW] = 0.2
    p[5, JAW] = 0.4
    p[5, BROW] = 0.3
    return p


def make_rig(n_vertices: int = 60, seed: int = 0):
    """A random linear rig: ``neutral [V, 3]`` (metres), ``deltas [52, V, 3]``, regions. Lip vertices
    0..11 (upper 0..5, lower 6..11, 1 cm apart at rest, shut by mouthClose), upper face 40..59."""
    rng = np.random.default_rng(seed)
    neutral = rng.normal(0, 0.05, (n_vertices, 3)).astype(np.float32)
    neutral[6:12] = neutral[0:6] - np.array([0, 0.01, 0], dtype=np.float32)
    deltas = rng.normal(0, 0.002, (52, n_vertices, 3)).astype(np.float32)
    deltas[:, 0:12] *= 0.1
    deltas[CLOSE, 0:6] = [0, -0.0075, 0]  # mouthClose ≥ 0.67 shuts the 1 cm gap
    deltas[CLOSE, 6:12] = [0, 0.0075, 0]
    deltas[JAW, 6:12] = [0, -0.015, 0.002]
    regions = {"lips": list(range(12)), "lip_upper": list(range(6)), "lip_lower": list(range(6, 12)),
               "upper_face": list(range(40, n_vertices))}
    return neutral, deltas, regions


def deform(neutral, deltas, weights):
    """``[T, V, 3]`` positions of the rig for ``weights [T, 52]``."""
    return neutral[None] + np.einsum("tk,kvc->tvc", weights, deltas)


def _utterance(rng, n_frames, fps, sr, style_gain):
    poses = class_poses()
    labels = np.zeros(n_frames, dtype=np.int64)
    t = rng.integers(2, 6)
    while t < n_frames - 3:
        dur = int(rng.integers(3, 10))
        labels[t : t + dur] = rng.integers(1, N_CLASSES)
        t += dur + int(rng.integers(0, 3))
    target = poses[labels] * style_gain
    # smooth (first-order, forward and backward: a zero-phase low-pass)
    m = target.copy()
    for i in range(1, n_frames):
        m[i] = 0.6 * m[i - 1] + 0.4 * target[i]
    for i in range(n_frames - 2, -1, -1):
        m[i] = 0.6 * m[i + 1] + 0.4 * m[i]
    blink = rng.integers(5, max(6, n_frames - 5))
    m[blink : blink + 3, [BLINK_L, BLINK_R]] = 0.9
    n = n_frames * sr // fps
    audio = np.zeros(n)
    tt = np.arange(n) / sr
    freq = np.array([0, 180, 420, 300, 650, 900])
    per_sample = labels[np.minimum((np.arange(n) * fps) // sr, n_frames - 1)]
    phase = 2 * np.pi * np.cumsum(freq[per_sample]) / sr
    amp = np.where(per_sample > 0, 0.3, 0.0)
    audio = amp * (np.sin(phase) + 0.3 * np.sin(2 * phase)) + rng.normal(0, 0.003, n)
    del tt
    return audio.astype(np.float32), np.clip(m, 0, 1).astype(np.float32), labels


def make_corpus(root, n_speakers: int = 3, n_sentences: int = 6, seconds: float = 2.0, layout: str = "facetalk",
                seed: int = 0, n_vertices: int = 60) -> Path:
    """Writes a synthetic corpus to ``root`` and returns the path."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    neutral, deltas, regions = make_rig(n_vertices, seed)
    fps = 30
    sr = 16000 if layout == "facetalk" else 22050
    motion_fps = 30 if layout == "facetalk" else 60
    for sub in ("wav", "vertices_npy") + (("motion", "splits") if layout == "facetalk" else ()):
        (root / sub).mkdir(parents=True, exist_ok=True)
    if layout == "facetalk":
        speakers = [f"voice{i}-style{i}" for i in range(n_speakers)]
    else:
        pool = VOCASET_TRAIN[:-1] + VOCASET_VAL[:1] + VOCASET_TEST[:1]  # the names only: data is synthetic
        speakers = pool[: n_speakers - 2] + pool[-2:] if n_speakers >= 3 else pool[:n_speakers]
    manifest, splits = [], {"train": [], "val": [], "test": [], "test_voices": []}
    templates = {}
    for si, spk in enumerate(speakers):
        gain = 0.8 + 0.2 * si
        templates[spk] = neutral + rng.normal(0, 0.002, neutral.shape).astype(np.float32)
        for k in range(n_sentences):
            uid = f"{spk}_sentence{k + 21:02d}" if layout == "vocaset" else f"{spk}_s{k + 1:02d}"
            n_frames = int(seconds * fps) + int(rng.integers(-6, 7))
            audio, weights, labels = _utterance(rng, n_frames, fps, sr, gain)
            verts = deform(templates[spk] if layout == "vocaset" else neutral, deltas, weights)
            if motion_fps == 60:  # interleave midpoints: frames [::2] are the 30 fps data
                mid = 0.5 * (verts[:-1] + verts[1:])
                v60 = np.empty((2 * len(verts) - 1,) + verts.shape[1:], dtype=np.float32)
                v60[0::2], v60[1::2] = verts, mid
                verts = v60
            write_wav(root / "wav" / f"{uid}.wav", audio, sr)
            np.save(root / "vertices_npy" / f"{uid}.npy", verts.reshape(len(verts), -1).astype(np.float32))
            if layout == "facetalk":
                np.save(root / "motion" / f"{uid}.npy", weights)
                split = "test_voices" if si == n_speakers - 1 else ("train" if k < n_sentences - 2 else ("val" if k == n_sentences - 2 else "test"))
                splits[split].append(uid)
                phones = []
                for i, lab in enumerate(labels):
                    name = ["sil", "m", "aa", "uw", "iy", "ah"][lab]
                    if phones and phones[-1][2] == name:
                        phones[-1][1] = (i + 1) / fps
                    else:
                        phones.append([i / fps, (i + 1) / fps, name])
                manifest.append({
                    "id": uid, "speaker": spk, "voice": f"voice{si}", "style": f"style{si}", "text": f"sentence {k}",
                    "duration": len(audio) / sr, "split": split, "phones": phones,
                })
    if layout == "facetalk":
        with open(root / "manifest.jsonl", "w") as f:
            for rec in manifest:
                f.write(json.dumps(rec) + "\n")
        for name, ids in splits.items():
            (root / "splits" / f"{name}.txt").write_text("".join(i + "\n" for i in ids))
        np.save(root / "template.npy", neutral)
    else:
        with open(root / "templates.pkl", "wb") as f:
            pickle.dump(templates, f, protocol=2)
    (root / "regions.json").write_text(json.dumps(regions))
    np.savez(root / "rig.npz", neutral=neutral, deltas=deltas, names=np.array(ARKIT_NAMES))
    return root
