"""Stage 1: train the VQ-VAE motion prior (eqs. 1–3) on motion alone.

    python -m facetalk_train.train_stage1 --config training/configs/stage1_arkit.json [--resume]
    torchrun --nproc_per_node=2 -m facetalk_train.train_stage1 --config …      (DDP)

Writes ``<out_dir>/checkpoint.pt`` (``model``: the VQ-VAE state_dict, ``config``: the resolved
config, ``model_config``: the ``VQVAEConfig``), ``best.pt`` when validating, and ``log.jsonl``
(losses, codebook perplexity, used codes, dead-code restarts). Dead codes (usage EMA below
``dead_code_threshold``) are re-initialised to random encoder outputs every ``restart_every``
steps until ``restart_until`` (default 80 % of the steps), so the prior ends on a settled codebook.
"""

from __future__ import annotations

from pathlib import Path

import torch

from .engine import Context, Log, TrainConfig, build_data, cli, train_loop
from .models.vqvae import VQVAE, VQVAEConfig


def build(cfg: dict, corpus) -> VQVAE:
    model_cfg = dict(cfg.get("model", {}))
    model_cfg.setdefault("motion_dim", corpus.load_motion(corpus.split("train")[0].id).shape[1])
    cfg["model"] = VQVAEConfig(**model_cfg).to_dict()
    return VQVAE(VQVAEConfig(**cfg["model"]))


def main(cfg: dict, resume: bool = False) -> Path:
    tc = TrainConfig(**cfg.get("train", {}))
    seed = int(cfg.get("seed", 0))
    ctx = Context(tc, seed)
    out_dir = Path(cfg.get("out_dir", "training/out/stage1"))
    out_dir.mkdir(parents=True, exist_ok=True)
    corpus, train_set = build_data(cfg, seed, needs_mel=False)
    model = build(cfg, corpus)
    restart_until = tc.restart_until if tc.restart_until is not None else int(0.8 * tc.max_steps)
    gen = torch.Generator().manual_seed(seed + 17)
    log = Log(out_dir, ctx)

    def after_step(m, step, batch, stats):
        if tc.restart_every and step % tc.restart_every == 0 and step < restart_until:
            mask = m.code_mask(batch["lengths"], batch["motion"].shape[1])
            n = m.quantizer.restart_dead_codes(stats["z"], mask, gen)
            if n:
                log.write({"step": step, "restarted_codes": n})

    extra = {"model_config": cfg["model"], "styles": corpus.styles, "data_hash": corpus.data_hash("train")}
    train_loop(model, cfg, corpus, train_set, ctx, out_dir, resume, after_step, extra)
    ctx.close()
    return out_dir


if __name__ == "__main__":
    config, args = cli(__doc__.splitlines()[1])
    main(config, args.resume)
