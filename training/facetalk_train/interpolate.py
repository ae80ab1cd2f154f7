"""Weight-space interpolation between a stage-2 checkpoint and a fine-tune of it (WiSE-FT,
Wortsman et al. 2022): ``θ(α) = (1 − α)·θ_base + α·θ_tuned`` for each tensor, so that a fine-tune
that trades one measure for another (e.g. the closure-weighted runs: more sealed bilabials on real
speech, a higher LVE on the corpus) can be taken part of the way. Both must be the same
architecture with the same tensors (a fine-tune started from the base is); the frozen prior is the
same in both and stays as it is.

    python -m facetalk_train.interpolate --base training/out/two_stage_whisper/step_1000.pt \\
        --tuned training/out/two_stage_whisper_cw20_synthetic/step_200.pt \\
        --alpha 0.25,0.5,0.75 --out training/out/wise_cw20

writes ``alpha_<1000·α>.pt`` per α (the tuned checkpoint's metadata, with ``interpolation``
recording both sources and α), which ``select_real --run`` scores like a run's steps.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from .engine import load_checkpoint, save_checkpoint


def interpolate(base: dict, tuned: dict, alpha: float) -> dict:
    """The state dict ``(1 − α)·base + α·tuned``; integer tensors (counters, indices) must agree
    and are kept."""
    if base.keys() != tuned.keys():
        missing = sorted(set(base) ^ set(tuned))
        raise ValueError(f"the checkpoints hold different tensors: {missing[:5]}")
    out = {}
    for name, b in base.items():
        t = tuned[name]
        if b.shape != t.shape:
            raise ValueError(f"{name}: shape {tuple(b.shape)} against {tuple(t.shape)}")
        if b.is_floating_point():
            out[name] = torch.lerp(b, t.to(b.dtype), alpha)
        elif torch.equal(b, t):
            out[name] = b.clone()
        else:
            raise ValueError(f"{name}: non-float tensor differs between the checkpoints")
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--base", type=Path, required=True)
    p.add_argument("--tuned", type=Path, required=True)
    p.add_argument("--alpha", required=True, help="comma-separated values in [0, 1]")
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args(argv)
    try:
        alphas = [float(x) for x in a.alpha.split(",")]
    except ValueError as e:
        raise SystemExit(f"interpolate: --alpha {a.alpha!r}: {e}") from e
    if any(not 0.0 <= x <= 1.0 for x in alphas):
        raise SystemExit(f"interpolate: --alpha values must lie in [0, 1], got {a.alpha}")
    try:
        base = load_checkpoint(a.base)
        tuned = load_checkpoint(a.tuned)
        if base["model_config"] != tuned["model_config"]:
            raise ValueError("the checkpoints' model configurations differ")
        for alpha in alphas:
            state = {k: v for k, v in tuned.items() if k not in ("optimizer", "rng")}
            state["model"] = interpolate(base["model"], tuned["model"], alpha)
            state["interpolation"] = {"base": str(a.base), "tuned": str(a.tuned), "alpha": alpha}
            path = a.out / f"alpha_{round(alpha * 1000):04d}.pt"
            save_checkpoint(path, **state)
            print(f"wrote {path} (alpha {alpha})")
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        raise SystemExit(f"interpolate: {e}") from e


if __name__ == "__main__":
    main()
