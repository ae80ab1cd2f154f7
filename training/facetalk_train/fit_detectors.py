"""Fits the frame detectors (``detectors``) of a two-stage checkpoint: both logistic units on the
training split's utterances, the rest of the model frozen; then, for each setting of the floors'
ramps in the grid, the lip-vertex error (LVE) on the corpus's ``val`` split. A setting whose LVE
there is above the unfloored model's is dropped (the floors must not cost lip accuracy on the
synthetic speech the motion is known for); each kept one is written as a checkpoint
(``detect_<k>.pt``, ``k`` its place in the grid; ``detect_00.pt``, without floors, always), which
``select_real --run`` scores like a run's steps. ``settings.json`` lists every setting with its
validation LVE and whether it was kept.

``--real DIR`` adds the frames of labelled real recordings (the layout of
``training.real_speech.train_set label``: ``manifest.json``, ``audio/``, ``phones/``) to the units'
training frames, labelled from their forced-aligned phones: sealed within a bilabial (P B M), open
within an open vowel. Their speakers must then be left out of checkpoint selection
(``select_real --selection-source``).

    python -m facetalk_train.fit_detectors --checkpoint training/out/RUN/step_600.pt \\
        --out training/out/RUN_detectors [--real training/data/real_train/labelled] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from .arkit import MOUTH_CLOSE
from .data import Corpus, DataConfig, MotionDataset, load_audio
from .detectors import DetectorsConfig, Ramp
from .engine import load_checkpoint, save_checkpoint
from .evaluate import BILABIALS, Rig, lip_errors, phone_events, truth_vertices
from .export import model_from_checkpoint
from .features import FrontEndConfig
from .inference import data_units, model_inputs
from .validate_real import OPEN_VOWELS, load_manifest, read_phones

SEAL_LABEL = 0.5  # a frame is "sealed" from this seal fraction up
L2 = 1e-4  # the units' weight penalty (on standardised features; not on the biases)
LBFGS_MAX_ITER = 500
# The floors' settings tried: (seal from, to), (open from, to, jaw_open); None: off.
GRID_SEAL = (None, (0.2, 0.4), (0.3, 0.5), (0.4, 0.6), (0.5, 0.7), (0.6, 0.8), (0.7, 0.9))
GRID_OPEN = (None, (0.3, 0.6, 0.3), (0.5, 0.8, 0.2), (0.6, 0.9, 0.2))
GATE_SPLIT = "val"


def phone_frames(phones, frames: int, fps: int, names=frozenset(OPEN_VOWELS)) -> np.ndarray:
    """``[frames]`` 1 where a frame lies in one of the phones ``names`` (lower case, default the
    open vowels) of ``phones`` (``read_phones`` rows)."""
    y = np.zeros(frames, np.float32)
    for s, e in phone_events(phones, fps, set(names)):
        y[s : min(e, frames - 1) + 1] = 1.0
    return y


@torch.no_grad()
def real_frames(model, directory: Path, frontend: dict, fps: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(features [N, d], labels [N, 2])`` of the labelled real recordings in ``directory``:
    sealed within a bilabial, open within an open vowel (style 0; positional phase 0)."""
    xs, ys = [], []
    for entry in load_manifest(directory):
        batch = model_inputs(load_audio(directory / entry["audio"]), {"frontend": frontend, "fps": fps})
        t = batch["num_frames"]
        phones = read_phones(directory / entry["phones"])
        xs.append(model.encode_audio(batch, t)[0])
        ys.append(torch.from_numpy(np.stack([phone_frames(phones, t, fps, BILABIALS), phone_frames(phones, t, fps)], 1)))
    if not xs:
        raise ValueError(f"{directory}: no recordings")
    return torch.cat(xs), torch.cat(ys)


@torch.no_grad()
def training_frames(model, corpus: Corpus) -> tuple[torch.Tensor, torch.Tensor]:
    """``(features [N, d], labels [N, 2])`` over the training split's utterances (no lead-ins,
    no crops; the Whisper phases of training, whose features are cached)."""
    ds = MotionDataset(corpus, "train", train=True)
    xs, ys = [], []
    for i in range(len(ds)):
        item = ds[i]
        motion = item["motion"].numpy()
        t = motion.shape[0]
        a = model.encode_audio({"mel": item["mel"][None], "style": torch.tensor([item["style"]])}, t)[0]
        phones = read_phones(corpus.root / "phones" / f"{item['id']}.tsv")
        seal = (motion[:, MOUTH_CLOSE] >= SEAL_LABEL).astype(np.float32)
        xs.append(a)
        ys.append(torch.from_numpy(np.stack([seal, phone_frames(phones, t, corpus.cfg.fps)], 1)))
    return torch.cat(xs), torch.cat(ys)


def fit(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(weight [2, d], bias [2])`` of two logistic units fitted to convergence: the mean binary
    cross-entropy plus ``L2 / 2 · |w|²`` on standardised features (a strictly convex problem, so
    one minimum whatever the start), full-batch L-BFGS from zero, folded back to act on the raw
    features. Deterministic: no initialisation or batch order to draw (the thirteenth session's
    minibatch Adam stopped short of the minimum, and its seed moved the gate's decision)."""
    x, y = x.double(), y.double()
    mu, sd = x.mean(0), x.std(0) + 1e-5
    z = (x - mu) / sd
    w = torch.zeros(2, x.shape[1], dtype=torch.float64, requires_grad=True)
    b = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w, b], lr=1.0, max_iter=LBFGS_MAX_ITER, history_size=20,
                            tolerance_grad=1e-9, tolerance_change=1e-12, line_search_fn="strong_wolfe")

    def objective():
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(z @ w.t() + b, y) + 0.5 * L2 * (w * w).sum()
        loss.backward()
        return loss

    opt.step(objective)
    objective()  # the gradient at the returned point (the line search's last trial may be another)
    with torch.no_grad():
        gradient = torch.cat([w.grad.flatten(), b.grad]).abs().max().item()
        if gradient > 1e-6:
            raise RuntimeError(f"the detectors' fit did not converge in {LBFGS_MAX_ITER} iterations "
                               f"(largest gradient {gradient:.2e})")
        weight = w / sd
        bias = b - (w * (mu / sd)).sum(1)
    return weight.float(), bias.float()


@torch.no_grad()
def gate_outputs(model, corpus: Corpus, frontend: dict, styles: list[str], rig: Rig, lips) -> list[tuple]:
    """``(motion [T, 52] in data units with the seal fraction, probabilities [T, 2], the truth's
    lip vertices [T, len(lips), 3])`` of each utterance of the ``GATE_SPLIT`` split, as
    ``evaluate`` runs a system (style by name, else the first)."""
    out = []
    for u in corpus.split(GATE_SPLIT):
        style = styles.index(u.style) if u.style in styles else 0
        batch = model_inputs(corpus.load_audio(u.id), {"frontend": frontend, "fps": corpus.cfg.fps}, style)
        gen = model.generate(batch, batch["num_frames"])
        truth = truth_vertices(corpus, u, rig)
        out.append((gen["motion"][0].numpy() / corpus.cfg.motion_scale, gen["detectors"][0].numpy(),
                    np.asarray(truth[:, lips], np.float32)))
    return out


def gate_lve(outputs, det: DetectorsConfig, rig: Rig, lips, unit_to_mm: float = 1000.0) -> float:
    """The mean per-frame maximum lip-vertex error (mm) of ``gate_outputs`` (made with the same
    ``lips``) floored by ``det``: ``evaluate``'s LVE, computed on the lip vertices alone."""
    lips = np.asarray(lips)
    lip_rig = Rig(rig.neutral[lips], rig.deltas[:, lips])
    every = np.arange(len(lips))
    errors = []
    for motion, probs, truth in outputs:
        pred = lip_rig.deform(data_units(motion, probs, det.to_dict(), "seal_fraction"))
        t = min(len(pred), len(truth))
        errors.append(lip_errors(truth[:t] * unit_to_mm, pred[:t] * unit_to_mm, every))
    return float(np.concatenate(errors).mean())


def grid() -> list[DetectorsConfig]:
    """The candidates' floors, ``detect_00`` (none) first."""
    return [DetectorsConfig(Ramp(*s) if s else None, Ramp(*o) if o else None) for s in GRID_SEAL for o in GRID_OPEN]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", type=Path, required=True, help="a two-stage stage-2 checkpoint")
    p.add_argument("--out", type=Path, required=True, help="where the candidates are written")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--real", type=Path, help="labelled real recordings whose frames join the training frames")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    try:
        state = load_checkpoint(a.checkpoint)
        mc = state["model_config"]
        if mc.get("system") != "two_stage":
            raise ValueError(f"{a.checkpoint}: frame detectors are for two_stage models, not {mc.get('system')}")
        data = dict(state["config"]["data"], quiet_lead_in=0.0, crop_frames=None, closure_weight=0.0, open_weight=0.0)
        if data.get("motion_space") != "arkit52" or data.get("mouth_close") != "seal_fraction":
            raise ValueError(f"{a.checkpoint}: frame detectors need arkit52 motion with a seal fraction")
        model = model_from_checkpoint(state)
        corpus = Corpus(DataConfig(**data))
        x, y = training_frames(model, corpus)
        frontend = FrontEndConfig(**data["frontend"]).to_dict()
        real = None
        if a.real:
            xr, yr = real_frames(model, a.real, frontend, corpus.cfg.fps)
            real = {"set": str(a.real), "frames": len(xr)}
            x, y = torch.cat([x, xr]), torch.cat([y, yr])
        weight, bias = fit(x, y)
        with torch.no_grad():
            logits = x @ weight.t() + bias
        accuracy = ((logits > 0).float() == y).float().mean(0).tolist()
        print(f"fitted on {len(x)} frames; positives {y.mean(0).tolist()}; accuracy {accuracy}")
        tensors = dict(state["model"], **{"detectors.weight": weight, "detectors.bias": bias})
        with_units = model_from_checkpoint(dict(state, model=tensors,
                                                model_config=dict(mc, detectors=DetectorsConfig().to_dict())))
        rig = Rig.load(corpus.root / "rig.npz")
        lips = json.loads((corpus.root / "regions.json").read_text())["lips"]
        outputs = gate_outputs(with_units, corpus, frontend, state.get("styles", []), rig, lips)
        base = None
        settings = []
        for k, det in enumerate(grid()):
            lve = gate_lve(outputs, det, rig, lips)
            base = lve if base is None else base
            kept = k == 0 or lve <= base
            print(f"detect_{k:02d} {det.to_dict()}: {GATE_SPLIT} LVE {lve:.4f} mm{'' if kept else ' (dropped)'}")
            settings.append({"checkpoint": f"detect_{k:02d}.pt", **det.to_dict(), f"{GATE_SPLIT}_lve_mm": lve,
                             "kept": kept})
            if not kept:
                continue
            out = {key: v for key, v in state.items() if key not in ("optimizer", "rng")}
            out["model_config"] = dict(mc, detectors=det.to_dict())
            out["config"] = dict(state["config"], model=out["model_config"])
            out["model"] = {key: v.clone() for key, v in tensors.items()}
            out["detectors"] = {"base": str(a.checkpoint), "frames": len(x), "train_accuracy": accuracy, "real": real}
            save_checkpoint(a.out / f"detect_{k:02d}.pt", **out)
        (a.out / "settings.json").write_text(json.dumps(settings, indent=2) + "\n")
        print(f"wrote {sum(s['kept'] for s in settings)} of {len(settings)} settings to {a.out}")
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        raise SystemExit(f"fit_detectors: {e}") from e


if __name__ == "__main__":
    main()
