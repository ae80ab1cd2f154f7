"""Checkpoint selection on real speech: every kept checkpoint of a stage-2 run (``step_<N>.pt``,
``best.pt``, ``checkpoint.pt``; train with ``--set train.keep_checkpoints=true``; also ``alpha_*.pt``
of ``interpolate`` and ``detect_*.pt`` of ``fit_detectors``) is exported and
scored by ``validate_real`` on the recordings of the ``selection`` split only; the one whose worst
class (bilabial closure, open-vowel opening, pause rest, rest in quiet: ``validate_real.quiet_rest``)
is highest wins; equal worst classes are decided by the second worst, and so on (``leximin``;
since 2026-12-24, thirteenth session: before, such ties went to the later step); then ties go
to the later step, and between equal steps to the first listed (``detect_00``, without floors,
before the other ``detect_*``). It is exported to ``--out`` and scored on the
held-out ``test`` split, which played no part in the choice.

    python -m facetalk_train.select_real --run training/out/two_stage_whisper --out EXPORT_DIR \\
        --rig CORPUS/rig.npz [--regions assets/face/regions.json] [--data training/data/real_speech] \\
        [--results training/results/selection.json] [--selection-source "pocketsphinx tests"]

``--run`` may be given more than once: the rule then chooses among the checkpoints of all the runs
(labelled ``RUN/STEP``), e.g. between a run's chosen step and the interpolations made from it.

``--selection-source`` (repeatable) narrows the selection split to some of its sources, for a
model trained on the others (e.g. on the Asterisk prompts of Allison Smith); the test split stays
the same.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import tempfile
from pathlib import Path

import torch

from .evaluate import Rig
from .export import export_checkpoint
from .validate_real import DEFAULT_DATA, REPO, SELECTION_SOURCES, validate

CLASSES = ("bilabial_closure", "open_vowel_opening", "pause_rest", "quiet_rest")


def leximin(overall: dict) -> tuple[float, ...]:
    """The class shares from the lowest up: compared in order, the worst class decides, then the
    second worst, and so on (a missing class counts as 0)."""
    return tuple(sorted(overall.get(c) or 0.0 for c in CLASSES))


def checkpoints(run: Path, prefix: str = "") -> list[tuple[str, Path]]:
    """``(prefix + label, path)`` of the run's kept checkpoints, by step (or interpolation weight)."""
    found = []
    # alpha_*: facetalk_train.interpolate; detect_*: facetalk_train.fit_detectors
    for pattern in ("step_*.pt", "alpha_*.pt", "detect_*.pt"):
        for path in sorted(run.glob(pattern), key=lambda p: int(re.findall(r"\d+", p.stem)[0])):
            found.append((prefix + path.stem, path))
    for name in ("best", "checkpoint"):
        if (run / f"{name}.pt").exists():
            found.append((prefix + name, run / f"{name}.pt"))
    if not found:
        raise FileNotFoundError(f"{run}: no checkpoints (step_*.pt, best.pt, checkpoint.pt)")
    return found


def candidates(runs: list[Path]) -> list[tuple[str, Path]]:
    """The kept checkpoints of all ``runs``, labelled ``RUN/STEP`` when there are several."""
    return [c for run in runs for c in checkpoints(run, f"{run.name}/" if len(runs) > 1 else "")]


def select(runs: list[Path], data: Path, rig: Rig, regions: dict,
           selection_sources=SELECTION_SOURCES) -> tuple[str, Path, dict]:
    """``(label, checkpoint, {label: selection-split overall})`` of the chosen checkpoint among
    those of ``runs``."""
    scores = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, path) in enumerate(candidates(runs)):
            exported = export_checkpoint(path, Path(tmp) / str(i))
            r = validate({label: exported}, data, rig, regions, split="selection",
                         selection_sources=selection_sources)
            step = json.loads((exported / "model.json").read_text())["training"]["steps"]
            scores[label] = {"checkpoint": str(path), "step": step, **r["systems"][label]["overall"]}
            print(f"{label:24s} step {scores[label]['step']}: " + "  ".join(
                f"{c} {100 * (scores[label][c] or 0):.1f}%" for c in CLASSES))
    best = max(scores, key=lambda k: (leximin(scores[k]), scores[k]["step"] or 0))
    return best, Path(scores[best]["checkpoint"]), scores


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", type=Path, action="append", required=True,
                   help="a stage-2 output directory (repeat to choose among several)")
    p.add_argument("--out", type=Path, required=True, help="where the chosen checkpoint is exported")
    p.add_argument("--rig", type=Path, required=True)
    p.add_argument("--regions", type=Path, default=REPO / "assets/face/regions.json")
    p.add_argument("--data", type=Path, default=DEFAULT_DATA)
    p.add_argument("--results", type=Path, default=REPO / "training/results/selection.json")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--selection-source", action="append", metavar="SOURCE",
                   help="choose on these selection sources only (repeat; default all)")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    try:
        regions = json.loads(a.regions.read_text())
        rig = Rig.load(a.rig)
        sources = tuple(a.selection_source or SELECTION_SOURCES)
        label, path, scores = select(a.run, a.data, rig, regions, sources)
        if a.out.exists():
            shutil.rmtree(a.out)
        export_checkpoint(path, a.out)
        test = validate({label: a.out}, a.data, rig, regions, split="test", by_file=True)
    except (OSError, ValueError, KeyError) as e:
        raise SystemExit(f"select_real: {e}") from e
    result = {"run": str(a.run[0]) if len(a.run) == 1 else [str(r) for r in a.run], "chosen": label,
              "rule": "max over checkpoints of the class shares on the selection split, lowest first (leximin)",
              "selection_sources": list(sources),
              "selection": scores, "test": test["systems"][label], "settings": test["settings"]}
    a.results.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.results.with_name(a.results.name + ".part")
    tmp.write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    tmp.replace(a.results)
    t = result["test"]["overall"]
    print(f"chosen {label} ({path}); held-out test: " + "  ".join(f"{c} {100 * (t[c] or 0):.1f}%" for c in CLASSES))
    print(f"exported to {a.out}; wrote {a.results}")


if __name__ == "__main__":
    main()
