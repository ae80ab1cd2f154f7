"""Corpus checks: phone timings against the audio, lip contact on bilabials in the vertex data,
weight ranges, NaN. Each returns a small report dict; ``ok`` says whether it passed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import acoustics
from .arpabet import BILABIALS, SIL, VOWELS, Segment

# Phones whose end should be followed by a rise in voicing energy when a sonorant follows. Not
# HH: between vowels English /h/ is mostly voiced (breathy), so voicing need not start after it.
VOICELESS = {SIL, "P", "T", "K", "F", "TH", "S", "SH", "CH"}
SONORANTS = VOWELS | {"M", "N", "NG", "L", "R", "W", "Y"}
ONSET_TOLERANCE = 0.030  # s


def predicted_onsets(segs: list[Segment], min_prev: float = 0.04, min_next: float = 0.04) -> list[tuple[float, str]]:
    """Boundaries voiceless -> sonorant (a voicing onset is expected there), with a label
    ``PREV>NEXT``. Both segments must last ``min_prev`` / ``min_next`` so the onset is clear."""
    out = []
    for a, b in zip(segs, segs[1:]):
        if a.phone in VOICELESS and b.phone in SONORANTS and a.dur >= min_prev and b.dur >= min_next:
            out.append((b.start, f"{a.phone}>{b.phone}"))
    return out


def onset_errors(audio: np.ndarray, rate: int, segs: list[Segment]) -> list[dict]:
    """For each predicted voicing onset, the signed error (s) of the nearest measured rise of
    voicing-band energy (None when there is no clear rise within 100 ms)."""
    low = acoustics.analyse(audio, rate)["low"]
    out = []
    for t, label in predicted_onsets(segs):
        m = acoustics.rise_near(low, t)
        out.append({"t": t, "label": label, "err": None if m is None else m - t})
    return out


def summarise_onsets(errors: list[dict], tolerance: float = ONSET_TOLERANCE) -> dict:
    """Median |error|, share within ``tolerance`` among the onsets with a clear rise, and the
    share of predicted onsets that had one."""
    found = np.array([abs(e["err"]) for e in errors if e["err"] is not None])
    n = len(errors)
    return {
        "onsets": n,
        "clear": int(len(found)),
        "median_abs_ms": float(np.median(found) * 1000) if len(found) else None,
        "p90_abs_ms": float(np.percentile(found, 90) * 1000) if len(found) else None,
        "within_tol": float((found <= tolerance).mean()) if len(found) else None,
        "mean_signed_ms": float(np.mean([e["err"] for e in errors if e["err"] is not None]) * 1000)
        if len(found) else None,
    }


def check_onsets(items: list[tuple[np.ndarray, int, list[Segment]]], min_within: float = 0.75,
                 tolerance: float = ONSET_TOLERANCE) -> dict:
    """Timings agree with the audio: of the clear voicing onsets, at least ``min_within`` lie
    within ``tolerance`` of the phone boundary and the median error is within it too."""
    errs = []
    for audio, rate, segs in items:
        errs += onset_errors(audio, rate, segs)
    s = summarise_onsets(errs, tolerance)
    s["ok"] = bool(s["clear"] and s["within_tol"] >= min_within and s["median_abs_ms"] <= tolerance * 1000)
    return s


# --------------------------------------------------------------------------------------------
# Motion and vertex checks
# --------------------------------------------------------------------------------------------


def check_weights(motion: np.ndarray) -> dict:
    """ARKit weights are finite and within [0, 1]."""
    finite = bool(np.isfinite(motion).all())
    lo, hi = (float(np.nanmin(motion)), float(np.nanmax(motion))) if motion.size else (0.0, 0.0)
    return {"ok": finite and lo >= 0.0 and hi <= 1.0, "finite": finite, "min": lo, "max": hi,
            "shape": list(motion.shape)}


def check_finite(arr: np.ndarray) -> dict:
    return {"ok": bool(np.isfinite(arr).all()), "shape": list(arr.shape)}


CONTACT_M = 0.001  # lips at most 1 mm apart at the midline count as touching
PASS_THROUGH_M = -0.003  # the upper lip more than 3 mm below the lower one is a mesh error


def lip_opening(vertices: np.ndarray, regions: dict) -> np.ndarray:
    """Per-frame vertical lip opening (m) at the midline: the y of the upper-lip-edge vertex
    nearest x = 0 minus that of the lower-lip-edge one (negative when the upper lip is below).
    ``vertices`` is (T, V*3) or (T, V, 3). (The same measure as the animator's own mesh test.)"""
    v = vertices.reshape(len(vertices), -1, 3).astype(np.float64)
    rows = np.arange(len(v))

    def midline(idx: np.ndarray) -> np.ndarray:
        pts = v[:, idx]  # (T, n, 3)
        k = np.abs(pts[:, :, 0]).argmin(1)
        return pts[rows, k]

    return midline(regions["lip_upper"])[:, 1] - midline(regions["lip_lower"])[:, 1]


def segment_frames(s: Segment, fps: float, n: int) -> np.ndarray:
    """Frames whose times k/fps lie in the segment (at least the one nearest its middle)."""
    a = int(np.ceil(s.start * fps - 1e-9))
    b = int(np.floor(s.end * fps - 1e-9))
    ks = np.arange(a, b + 1)
    if not len(ks):
        ks = np.array([int(round(0.5 * (s.start + s.end) * fps))])
    return ks[(ks >= 0) & (ks < n)]


def bilabial_contacts(segs: list[Segment], opening: np.ndarray, fps: float,
                      contact: float = CONTACT_M) -> list[dict]:
    """For each bilabial segment, the smallest midline lip opening over its frames."""
    out = []
    for s in segs:
        if s.phone not in BILABIALS:
            continue
        ks = segment_frames(s, fps, len(opening))
        m = float(opening[ks].min()) if len(ks) else float("inf")
        out.append({"t": round(s.start, 4), "phone": s.phone, "dur": round(s.dur, 4),
                    "min_opening_mm": round(m * 1000, 3), "contact": m <= contact})
    return out


def check_bilabials(items: list[tuple[list[Segment], np.ndarray]], regions: dict, fps: float) -> dict:
    """Every bilabial (P, B, M) closes the lips in the vertex data, and no frame pushes the
    upper lip through the lower. ``items``: (segments, vertices (T, V*3)) pairs."""
    rows, worst_through = [], 0.0
    for segs, verts in items:
        op = lip_opening(verts, regions)
        rows += bilabial_contacts(segs, op, fps)
        worst_through = min(worst_through, float(op.min()) if len(op) else 0.0)
    missed = [r for r in rows if not r["contact"]]
    return {"ok": bool(rows) and not missed and worst_through >= PASS_THROUGH_M,
            "bilabials": len(rows), "missed": len(missed),
            "worst_opening_mm": max((r["min_opening_mm"] for r in rows), default=None),
            "min_opening_any_frame_mm": round(worst_through * 1000, 3),
            "examples_missed": missed[:10]}


def load_regions(path: Path) -> dict:
    d = json.loads(Path(path).read_text())
    return {k: np.asarray(v, dtype=np.int64) for k, v in d.items() if isinstance(v, list)}
