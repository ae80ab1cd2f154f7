"""Evaluation: LVE, FDD and bilabial closure on held-out sets; writes ``results/ablations.json``.

All metrics are computed on vertices of the evaluation head, in millimetres (``unit_to_mm`` converts
the head's units, 1000 for metres). An ``arkit52`` model's weights are deformed with the head's rig
(``rig.npz``: ``neutral [V, 3]``, ``deltas [52, V, 3]`` in canonical ARKit order); a ``vertices``
model's offsets are added to the speaker's template. The ground truth is the corpus's
``vertices_npy`` when present, else the rig deformed by the ground-truth weights. Both sequences are
cut to the shorter length.

- **LVE** (``lve_mm``): for each frame the maximum over the lip vertices of the L2 distance between
  prediction and ground truth; averaged over all frames of all sequences (FaceFormer's definition).
  ``lve_sq`` (mm²): the same with squared distances, as CodeTalker's ``cal_metric.py`` reports.
- **FDD** (mm²): per sequence, with ``m = verts − template``, for each upper-face vertex ``v``
  ``s_v = std_t(‖m[t, v]‖²)`` (population std); the sequence's score is ``mean_v s_v``; FDD is the
  mean over sequences of ``score_gt − score_pred`` (signed, as CodeTalker).
- **Bilabial closure** (``bilabial_closure``, 0–1): the fraction of bilabial events during which the
  predicted lips close: the lip gap (mean over the ``lip_upper`` vertices of the distance to the
  ``lip_lower`` polyline) falls below ``closure_mm`` on at least one frame of the event
  (± ``tolerance_frames``). Events are the manifest's ``p``/``b``/``m`` phones when it has phone
  timings, else the ground truth's own closures within speech (runs of closed frames, at most
  ``max_closure_s`` long, with open frames on both sides). ``null`` when the head has no lip arcs or
  no event occurs.

Output (the issue's format): ``{"<test set>": {"<system>": {"lve_mm", "lve_sq", "fdd",
"bilabial_closure"}}}``; counts, settings and each system's motion space, look-ahead (ms) and
training steps go to ``<out>.meta.json`` beside it.

    python -m facetalk_train.evaluate --data CORPUS --system two_stage=EXPORT_DIR \\
        --system no_codebook=… --system voca_style=… --system two_stage_vertex=… \\
        [--rig CORPUS/rig.npz] [--regions CORPUS/regions.json] [--out training/results/ablations.json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from .data import Corpus, DataConfig
from .export import load_exported
from .arkit import decode_seal
from .inference import animate

BILABIALS = {"p", "b", "m"}
DEFAULT_TEST_SETS = {"test_sentences": "test", "test_voices": "test_voices"}
RESULTS = Path(__file__).resolve().parents[1] / "results" / "ablations.json"


@dataclass
class Rig:
    neutral: np.ndarray  # [V, 3]
    deltas: np.ndarray  # [52, V, 3]

    @staticmethod
    def load(path) -> "Rig":
        with np.load(path) as z:
            return Rig(z["neutral"].astype(np.float32), z["deltas"].astype(np.float32))

    def deform(self, weights: np.ndarray) -> np.ndarray:
        """``[T, V, 3]`` for ``weights [T, 52]``."""
        return self.neutral[None] + np.einsum("tk,kvc->tvc", weights.astype(np.float32), self.deltas)


# ----------------------------------------------------------------------------------------------
# Metrics on vertex sequences (millimetres)


def lip_errors(gt: np.ndarray, pred: np.ndarray, lips) -> np.ndarray:
    """Per-frame maximum lip-vertex L2 distance ``[T]``."""
    d = np.linalg.norm(gt[:, lips] - pred[:, lips], axis=-1)
    return d.max(axis=1)


def dynamics_score(verts: np.ndarray, template: np.ndarray, upper) -> float:
    """CodeTalker's per-sequence upper-face dynamics: ``mean_v std_t ‖verts − template‖²``."""
    m = verts[:, upper] - template[None, upper]
    return float(np.square(m).sum(-1).std(axis=0).mean())


def lip_gap(verts: np.ndarray, upper_arc, lower_arc) -> np.ndarray:
    """``[T]``: mean over upper-arc vertices of the distance to the lower lip line (the polyline
    through the lower-arc vertices in their order). A sealed mouth measures ~0 whatever the two
    arcs' vertex spacing (the distance to the nearest lower *vertex* is ~1.1 mm on the default
    head at rest)."""
    u, line = verts[:, upper_arc], verts[:, lower_arc]
    a, b = (line[:, :-1], line[:, 1:]) if line.shape[1] > 1 else (line, line)
    ab = b - a
    length2 = np.maximum(np.einsum("tsc,tsc->ts", ab, ab), 1e-20)
    t = np.einsum("tusc,tsc->tus", u[:, :, None] - a[:, None], ab) / length2[:, None]
    foot = a[:, None] + np.clip(t, 0.0, 1.0)[..., None] * ab[:, None]
    return np.linalg.norm(u[:, :, None] - foot, axis=-1).min(axis=2).mean(axis=1)


def phone_events(phones, fps: int, names=BILABIALS) -> list[tuple[int, int]]:
    """``(first, last)`` frames of the phones in ``names`` (lower case, default the bilabials)
    from ``[[start, end, phone], …]`` or dicts; stress digits are ignored."""
    events = []
    for ph in phones or []:
        if isinstance(ph, dict):
            start, end, name = ph["start"], ph["end"], ph["phone"]
        else:
            start, end, name = ph[:3]
        if str(name).lower().rstrip("012") in names:
            first = int(np.floor(start * fps))
            events.append((first, max(first, int(np.ceil(end * fps)) - 1)))
    return events


def closure_events(gt_gap: np.ndarray, closure_mm: float, max_frames: int) -> list[tuple[int, int]]:
    """Runs of ground-truth closed frames bounded by open frames, at most ``max_frames`` long."""
    closed = gt_gap < closure_mm
    events, t = [], 0
    while t < len(closed):
        if closed[t]:
            s = t
            while t < len(closed) and closed[t]:
                t += 1
            if s > 0 and t < len(closed) and t - s <= max_frames:
                events.append((s, t - 1))
        else:
            t += 1
    return events


def closure_hits(pred_gap: np.ndarray, events, closure_mm: float, tolerance: int) -> list[bool]:
    hits = []
    for s, e in events:
        lo, hi = max(0, s - tolerance), min(len(pred_gap), e + tolerance + 1)
        if lo < hi:
            hits.append(bool((pred_gap[lo:hi] < closure_mm).any()))
    return hits


# ----------------------------------------------------------------------------------------------
# Running a system over a test set


class SpeechSystem:
    """An exported model: speech → motion in data units (the systems of the results table)."""

    def __init__(self, model, config: dict, default_style: int = 0):
        self.model, self.config, self.default_style = model, config, default_style
        self.name, self.motion_space, self.fps = config["system"], config["motion_space"], config["fps"]

    def predict(self, corpus: Corpus, u) -> np.ndarray:
        styles = self.config["styles"]
        style = styles.index(u.style) if u.style in styles else self.default_style
        return animate(self.model, self.config, corpus.load_audio(u.id), style)


class PriorReconstruction:
    """A stage-1 checkpoint's reconstruction of the ground-truth motion (encode → quantize → decode,
    no speech): the error the codebook and prior decoder alone leave, the floor under a two-stage
    model that uses this prior."""

    def __init__(self, checkpoint):
        from .engine import load_checkpoint
        from .models.vqvae import VQVAE, VQVAEConfig

        state = load_checkpoint(checkpoint)
        self.model = VQVAE(VQVAEConfig(**state["model_config"])).eval()
        self.model.load_state_dict(state["model"])
        self.data = DataConfig(**state["config"].get("data", {}))  # as the training run resolved it
        self.name, self.motion_space, self.fps = "vqvae", self.data.motion_space, self.data.fps
        self._corpus: Corpus | None = None

    def predict(self, corpus: Corpus, u) -> np.ndarray:
        if self._corpus is None:  # the evaluation corpus read with the prior's own data settings
            self._corpus = Corpus(replace(self.data, root=corpus.cfg.root, crop_frames=None))
        c = self._corpus
        motion = torch.from_numpy(c.load_motion(u.id))[None]
        recon = self.model(motion)[0][0].numpy() / c.cfg.motion_scale
        return decode_seal(recon) if c.cfg.motion_space == "arkit52" and c.cfg.mouth_close == "seal_fraction" else recon


def truth_vertices(corpus: Corpus, u, rig: Rig | None) -> np.ndarray:
    """``u``'s ground-truth vertices ``[T, V, 3]``: the corpus's own, else ``rig`` deformed by its
    ARKit weights."""
    gt = corpus.load_vertices(u.id)
    if gt is None:
        if rig is None:
            raise ValueError("no vertices_npy and no rig: cannot evaluate")
        gt = rig.deform(corpus.load_motion(u.id, raw=True) / corpus.cfg.motion_scale)
    return gt


def evaluate_system(system, corpus: Corpus, utterances, rig: Rig | None, regions: dict,
                    unit_to_mm: float = 1000.0, closure_mm: float = 1.0, tolerance_frames: int = 1,
                    max_closure_s: float = 0.5) -> dict:
    """The metrics of one ``SpeechSystem`` or ``PriorReconstruction`` on ``utterances``."""
    fps = system.fps
    lips, upper = regions["lips"], regions["upper_face"]
    arcs = regions.get("lip_upper"), regions.get("lip_lower")
    errors, sq_errors, fdd_terms, hits = [], [], [], []
    for u in utterances:
        pred = system.predict(corpus, u)
        gt = truth_vertices(corpus, u, rig)
        if system.motion_space == "arkit52":
            if rig is None:
                raise ValueError(f"{system.name}: an arkit52 model needs --rig")
            pred_v, template = rig.deform(pred), rig.neutral
        else:
            template = corpus.template(u.speaker)
            pred_v = template[None] + pred.reshape(len(pred), -1, 3)
        t = min(len(pred_v), len(gt))
        gt_mm, pred_mm, tmpl_mm = gt[:t] * unit_to_mm, pred_v[:t] * unit_to_mm, template * unit_to_mm
        e = lip_errors(gt_mm, pred_mm, lips)
        errors.append(e)
        sq_errors.append(np.square(np.linalg.norm(gt_mm[:, lips] - pred_mm[:, lips], axis=-1)).max(axis=1))
        fdd_terms.append(dynamics_score(gt_mm, tmpl_mm, upper) - dynamics_score(pred_mm, tmpl_mm, upper))
        if arcs[0] and arcs[1]:
            pred_gap = lip_gap(pred_mm, *arcs)
            if "phones" in u.meta:
                events = [(s, min(e_, t - 1)) for s, e_ in phone_events(u.meta["phones"], fps) if s < t]
            else:
                events = closure_events(lip_gap(gt_mm, *arcs), closure_mm, int(max_closure_s * fps))
            hits += closure_hits(pred_gap, events, closure_mm, tolerance_frames)
    frames = np.concatenate(errors) if errors else np.zeros(0)
    return {
        "lve_mm": float(frames.mean()) if frames.size else None,
        "lve_sq": float(np.concatenate(sq_errors).mean()) if frames.size else None,
        "fdd": float(np.mean(fdd_terms)) if fdd_terms else None,
        "bilabial_closure": float(np.mean(hits)) if hits else None,
        "_counts": {"utterances": len(errors), "frames": int(frames.size), "bilabial_events": len(hits)},
    }


# What the forked workers of ``evaluate(jobs > 1)`` read (set before the pool forks).
_SHARED: dict = {}


def _evaluate_task(task: tuple[str, str]) -> dict:
    set_name, name = task
    s = _SHARED
    torch.set_num_threads(1)
    with torch.no_grad():
        return evaluate_system(s["systems"][name], s["corpus"], s["utterances"][set_name], s["rig"],
                               s["regions"], **s["kw"])


def evaluate(systems: dict, data_cfg: DataConfig, test_sets: dict, rig: Rig | None, regions: dict,
             out: Path | None = RESULTS, max_utterances: int | None = None, priors: dict | None = None,
             jobs: int = 1, **kw) -> dict:
    """``systems``: name → exported directory (or a ``(model, config)`` pair); ``priors``: name →
    stage-1 checkpoint, evaluated as ``PriorReconstruction``. ``jobs`` > 1 evaluates the (test set,
    system) pairs in that many forked processes, one thread each."""
    corpus = Corpus(data_cfg)
    results, meta = {}, {"settings": dict(kw), "counts": {}, "systems": {}}
    loaded = {}
    for name, s in systems.items():
        model, config = load_exported(s) if isinstance(s, (str, Path)) else s
        loaded[name] = SpeechSystem(model, config)
        meta["systems"][name] = {
            "motion_space": config["motion_space"],
            "lookahead_ms": (config.get("lookahead") or {}).get("total_ms"),
            "steps": (config.get("training") or {}).get("steps"),
        }
    for name, checkpoint in (priors or {}).items():
        loaded[name] = PriorReconstruction(checkpoint)
        meta["systems"][name] = {"motion_space": loaded[name].motion_space, "prior_reconstruction": True}
    utterances = {set_name: corpus.split(split)[: max_utterances or None] for set_name, split in test_sets.items()}
    tasks = [(set_name, name) for set_name in test_sets for name in loaded]
    _SHARED.update(systems=loaded, corpus=corpus, utterances=utterances, rig=rig, regions=regions, kw=kw)
    try:
        if jobs > 1 and len(tasks) > 1:
            with mp.get_context("fork").Pool(min(jobs, len(tasks))) as pool:
                scores = pool.map(_evaluate_task, tasks, chunksize=1)
        else:
            with torch.no_grad():
                scores = [evaluate_system(loaded[n], corpus, utterances[t], rig, regions, **kw) for t, n in tasks]
    finally:
        _SHARED.clear()
    for (set_name, name), r in zip(tasks, scores):
        meta["counts"].setdefault(set_name, {})[name] = r.pop("_counts")
        results.setdefault(set_name, {})[name] = r
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
        out.with_suffix(".meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return results


def main():
    p = argparse.ArgumentParser(description="LVE / FDD / bilabial closure of exported systems.")
    p.add_argument("--data", required=True, help="corpus root")
    p.add_argument("--data-config", help="JSON with DataConfig fields (layout, file names, …)")
    p.add_argument("--system", action="append", default=[], metavar="NAME=DIR", help="an exported model")
    p.add_argument("--prior", action="append", default=[], metavar="NAME=CHECKPOINT",
                   help="a stage-1 checkpoint: its reconstruction of the ground truth (the codebook's floor)")
    p.add_argument("--test-set", action="append", metavar="NAME=SPLIT", help="default: test_sentences=test, test_voices=test_voices")
    p.add_argument("--rig", help="rig.npz of the evaluation head (default: <data>/rig.npz if present)")
    p.add_argument("--regions", help="regions.json with lips, upper_face, lip_upper, lip_lower (default: <data>/regions.json)")
    p.add_argument("--unit-to-mm", type=float, default=1000.0)
    p.add_argument("--closure-mm", type=float, default=1.0)
    p.add_argument("--max-utterances", type=int)
    p.add_argument("--out", default=str(RESULTS))
    p.add_argument("--threads", type=int, default=1, help="torch threads (more are slower on a busy CPU)")
    p.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)),
                   help="processes, one (test set, system) pair each at a time (default: the CPUs)")
    a = p.parse_args()
    if not a.system and not a.prior:
        p.error("give at least one --system or --prior")
    torch.set_num_threads(a.threads)
    dc = json.loads(Path(a.data_config).read_text()) if a.data_config else {}
    dc["root"] = a.data
    dc.setdefault("motion_space", "arkit52")
    data_cfg = DataConfig(**dc)
    data_cfg.crop_frames = None
    root = Path(a.data)
    rig_path = Path(a.rig) if a.rig else root / "rig.npz"
    rig = Rig.load(rig_path) if rig_path.exists() else None
    regions = json.loads(Path(a.regions or root / "regions.json").read_text())
    systems = dict(s.split("=", 1) for s in a.system)
    test_sets = dict(s.split("=", 1) for s in a.test_set) if a.test_set else DEFAULT_TEST_SETS
    priors = dict(s.split("=", 1) for s in a.prior)
    res = evaluate(systems, data_cfg, test_sets, rig, regions, Path(a.out), a.max_utterances, priors,
                   a.jobs, unit_to_mm=a.unit_to_mm, closure_mm=a.closure_mm)
    print(json.dumps(res, indent=2, sort_keys=True))


if __name__ == "__main__":
    main()
