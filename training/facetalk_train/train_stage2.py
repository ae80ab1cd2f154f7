"""Stage 2 (and the ablations): train speech → motion with the frozen stage-1 prior.

    python -m facetalk_train.train_stage2 --config training/configs/stage2_arkit.json [--resume]
    torchrun --nproc_per_node=2 -m facetalk_train.train_stage2 --config …      (DDP)

``model.system``: ``two_stage`` (needs ``stage1_checkpoint``; eq. 5), ``no_codebook`` (same backbone,
direct regression) or ``voca_style`` (frame-wise one-stage). ``motion_dim`` and ``n_styles`` are
filled in from the data. Writes ``<out_dir>/checkpoint.pt`` (``model``: the full state_dict, the
frozen prior under ``prior.``), ``best.pt`` when validating (``train.val_every``; use
``train.val_split`` = a held-out-voice split for model selection) and ``log.jsonl``.

``init_checkpoint`` (optional): a stage-2 checkpoint whose weights the model starts from (a
fine-tune: same architecture and styles; optimiser, step and schedule start afresh).
"""

from __future__ import annotations

from pathlib import Path

from .engine import Context, TrainConfig, build_data, cli, load_checkpoint, train_loop
from .models import build_model
from .models.vqvae import VQVAE, VQVAEConfig


def build(cfg: dict, corpus, prior_state: dict | None = None):
    """The model of ``cfg["model"]``; for ``two_stage`` the prior comes from ``prior_state`` (a
    stage-1 checkpoint) — frozen."""
    mc = dict(cfg.get("model", {}))
    mc.setdefault("system", "two_stage")
    mc.setdefault("motion_dim", corpus.load_motion(corpus.split("train")[0].id).shape[1])
    mc.setdefault("n_styles", len(corpus.styles))
    mc.setdefault("fps", corpus.cfg.fps)
    prior = None
    if mc["system"] == "two_stage":
        if prior_state is None:
            raise ValueError("two_stage needs stage1_checkpoint")
        prior = VQVAE(VQVAEConfig(**prior_state["model_config"]))
        prior.load_state_dict(prior_state["model"])
    model = build_model(mc, prior)
    cfg["model"] = model.cfg.to_dict()
    return model


def init_from(model, path, styles: list[str]) -> None:
    """Loads a stage-2 checkpoint's weights into ``model`` (all keys must match; the styles too,
    since their embedding rows are indexed by name order)."""
    state = load_checkpoint(path)
    theirs = list(state.get("styles") or [])
    if theirs != list(styles):
        raise ValueError(f"{path}: styles {theirs} differ from this corpus's {list(styles)}")
    model.load_state_dict(state["model"], strict=True)


def encoder_input(cfg: dict) -> str:
    enc = cfg.get("model", {}).get("encoder", {})
    return "audio" if enc.get("type") == "wav2vec2" else "mel"


def main(cfg: dict, resume: bool = False) -> Path:
    tc = TrainConfig(**cfg.get("train", {}))
    seed = int(cfg.get("seed", 0))
    ctx = Context(tc, seed)
    out_dir = Path(cfg.get("out_dir", "training/out/stage2"))
    out_dir.mkdir(parents=True, exist_ok=True)
    kind = encoder_input(cfg)
    corpus, train_set = build_data(cfg, seed, needs_mel=kind == "mel", needs_audio=kind == "audio")
    prior_state = None
    if cfg.get("model", {}).get("system", "two_stage") == "two_stage":
        prior_state = load_checkpoint(cfg["stage1_checkpoint"])
        ours = cfg.get("data", {}).get("mouth_close", "weight")
        theirs = prior_state.get("config", {}).get("data", {}).get("mouth_close", "weight")
        if ours != theirs:
            raise ValueError(f"{cfg['stage1_checkpoint']}: the prior was trained with data.mouth_close="
                             f"{theirs!r}, this run uses {ours!r}")
    model = build(cfg, corpus, prior_state)
    if cfg.get("init_checkpoint") and not (resume and (out_dir / "checkpoint.pt").exists()):
        init_from(model, cfg["init_checkpoint"], corpus.styles)
    extra = {"model_config": cfg["model"], "styles": corpus.styles, "data_hash": corpus.data_hash("train")}
    train_loop(model, cfg, corpus, train_set, ctx, out_dir, resume, extra_state=extra)
    ctx.close()
    return out_dir


if __name__ == "__main__":
    config, args = cli(__doc__.splitlines()[1])
    main(config, args.resume)
