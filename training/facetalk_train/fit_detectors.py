"""Fits the frame detectors (``detectors``) of a two-stage checkpoint: both logistic units on the
training split's utterances, the rest of the model frozen, then one checkpoint per setting of the
floors' ramps (``detect_<k>.pt``; ``detect_00.pt`` has no floors), which ``select_real --run``
scores like a run's steps; ``settings.json`` lists them.

    python -m facetalk_train.fit_detectors --checkpoint training/out/RUN/step_600.pt \\
        --out training/out/RUN_detectors [--threads 2]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from .arkit import MOUTH_CLOSE
from .data import Corpus, DataConfig, MotionDataset
from .detectors import DetectorsConfig, Ramp
from .engine import load_checkpoint, save_checkpoint
from .evaluate import phone_events
from .export import model_from_checkpoint
from .validate_real import OPEN_VOWELS, read_phones

SEAL_LABEL = 0.5  # a frame is "sealed" from this seal fraction up
EPOCHS = 30
BATCH = 1024
LR = 1e-3
WEIGHT_DECAY = 1e-4
# The floors' settings written as candidates: (seal from, to), (open from, to, jaw_open); None: off.
GRID_SEAL = (None, (0.2, 0.4), (0.3, 0.5), (0.4, 0.6))
GRID_OPEN = (None, (0.3, 0.6, 0.3), (0.4, 0.7, 0.3), (0.5, 0.8, 0.3))


def open_vowel_frames(phones, frames: int, fps: int) -> np.ndarray:
    """``[frames]`` 1 where a frame lies in an open vowel of ``phones`` (``read_phones`` rows)."""
    y = np.zeros(frames, np.float32)
    for s, e in phone_events(phones, fps, set(OPEN_VOWELS)):
        y[s : e + 1] = 1.0
    return y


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
        ys.append(torch.from_numpy(np.stack([seal, open_vowel_frames(phones, t, corpus.cfg.fps)], 1)))
    return torch.cat(xs), torch.cat(ys)


def fit(x: torch.Tensor, y: torch.Tensor, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """``(weight [2, d], bias [2])`` of two logistic units (binary cross-entropy, Adam) on
    standardised features, folded back to act on the raw features."""
    g = torch.Generator().manual_seed(seed)
    mu, sd = x.mean(0), x.std(0) + 1e-5
    z = (x - mu) / sd
    torch.manual_seed(seed)
    unit = torch.nn.Linear(x.shape[1], 2)
    opt = torch.optim.Adam(unit.parameters(), LR, weight_decay=WEIGHT_DECAY)
    for _ in range(EPOCHS):
        perm = torch.randperm(len(z), generator=g)
        for b in range(0, len(perm), BATCH):
            j = perm[b : b + BATCH]
            loss = torch.nn.functional.binary_cross_entropy_with_logits(unit(z[j]), y[j])
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        weight = unit.weight / sd
        bias = unit.bias - (unit.weight * (mu / sd)).sum(1)
    return weight.detach(), bias.detach()


def grid() -> list[DetectorsConfig]:
    """The candidates' floors, ``detect_00`` (none) first."""
    return [DetectorsConfig(Ramp(*s) if s else None, Ramp(*o) if o else None) for s in GRID_SEAL for o in GRID_OPEN]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", type=Path, required=True, help="a two-stage stage-2 checkpoint")
    p.add_argument("--out", type=Path, required=True, help="where the candidates are written")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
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
        weight, bias = fit(x, y, a.seed)
        with torch.no_grad():
            logits = x @ weight.t() + bias
        accuracy = ((logits > 0).float() == y).float().mean(0).tolist()
        print(f"fitted on {len(x)} frames; positives {y.mean(0).tolist()}; accuracy {accuracy}")
        settings = []
        for k, det in enumerate(grid()):
            out = {key: v for key, v in state.items() if key not in ("optimizer", "rng")}
            out["model_config"] = dict(mc, detectors=det.to_dict())
            out["config"] = dict(state["config"], model=out["model_config"])
            out["model"] = dict(state["model"], **{"detectors.weight": weight.clone(), "detectors.bias": bias.clone()})
            out["detectors"] = {"base": str(a.checkpoint), "frames": len(x), "train_accuracy": accuracy}
            path = a.out / f"detect_{k:02d}.pt"
            save_checkpoint(path, **out)
            settings.append({"checkpoint": path.name, **det.to_dict()})
        (a.out / "settings.json").write_text(json.dumps(settings, indent=2) + "\n")
        print(f"wrote {len(settings)} candidates to {a.out}")
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        raise SystemExit(f"detectors: {e}") from e


if __name__ == "__main__":
    main()
