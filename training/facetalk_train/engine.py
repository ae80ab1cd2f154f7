"""What both training stages share: JSON configs, seeding and determinism, devices, torch DDP
(``torchrun``; gloo on CPU, nccl on GPUs), data loaders, checkpoints and the training loop.

A config file is JSON::

    {"seed": 0, "out_dir": "training/out/stage1",
     "data": {DataConfig fields}, "model": {model config fields},
     "train": {TrainConfig fields}, "stage1_checkpoint": "…"  (stage 2, two_stage only)}

``--set a.b=value`` on the command line overrides a field (value parsed as JSON if it parses).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import random
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

from . import features as fe
from .data import Corpus, DataConfig, MotionDataset, collate


@dataclass
class TrainConfig:
    batch_size: int = 16  # per process
    lr: float = 1e-4
    weight_decay: float = 0.0
    max_steps: int = 1000
    warmup_steps: int = 0
    lr_schedule: str = "constant"  # constant | cosine
    grad_clip: float | None = 1.0
    log_every: int = 50
    ckpt_every: int = 500
    keep_checkpoints: bool = False  # also keep step_<N>.pt every ckpt_every steps (selection on real speech)
    val_every: int | None = None
    val_split: str = "val"
    val_max_items: int = 64
    device: str = "auto"  # auto | cpu | cuda
    num_threads: int = 1  # per process; on a shared, loaded 2-core machine 2 threads ran 30× slower
    deterministic: bool = True
    restart_every: int = 100  # stage 1: dead-code restarts every N steps (0: off)
    restart_until: int | None = None  # stop restarting after this step (default: 80 % of max_steps)


def load_config(path: str | None, overrides: list[str] = ()) -> dict:
    cfg = json.loads(Path(path).read_text()) if path else {}
    for item in overrides:
        key, _, raw = item.partition("=")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        node = cfg
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return cfg


def cli(description: str):
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--config", help="JSON config file")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    parser.add_argument("--out", help="output directory (default: the config's out_dir)")
    parser.add_argument("--resume", action="store_true", help="continue from <out>/checkpoint.pt")
    args = parser.parse_args()
    cfg = load_config(args.config, args.set)
    if args.out:
        cfg["out_dir"] = args.out
    return cfg, args


# ----------------------------------------------------------------------------------------------
# Processes and devices


class Context:
    """Rank, world size and device of this process."""

    def __init__(self, train: TrainConfig, seed: int):
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        use_cuda = train.device == "cuda" or (train.device == "auto" and torch.cuda.is_available())
        if use_cuda:
            torch.cuda.set_device(self.local_rank)
            self.device = torch.device("cuda", self.local_rank)
        else:
            self.device = torch.device("cpu")
        if self.world > 1 and not dist.is_initialized():
            dist.init_process_group("nccl" if use_cuda else "gloo")
        torch.set_num_threads(max(1, train.num_threads))
        seed_everything(seed)
        if train.deterministic:
            torch.use_deterministic_algorithms(True, warn_only=True)
            os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
            torch.backends.cudnn.benchmark = False

    @property
    def is_main(self):
        return self.rank == 0

    @property
    def distributed(self):
        return self.world > 1

    def barrier(self):
        if self.distributed:
            dist.barrier()

    def all_mean(self, value: float) -> float:
        if not self.distributed:
            return value
        t = torch.tensor([value], dtype=torch.float64, device=self.device if self.device.type == "cuda" else "cpu")
        dist.all_reduce(t)
        return float(t) / self.world

    def close(self):
        """Tears the process group down. Garbage is collected first: a DDP wrapper left in a
        reference cycle (the likely culprit) otherwise keeps the gloo group alive past
        ``destroy_process_group``, and its threads abort the process at interpreter exit
        ("terminate called without an active exception": 3 of 28 two-process runs on a loaded
        2-core machine failed so, none of 120 with the collection)."""
        if self.distributed and dist.is_initialized():
            gc.collect()
            dist.destroy_process_group()


def seed_everything(seed: int):
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def to_device(batch: dict, device) -> dict:
    return {k: (v.to(device) if torch.is_tensor(v) else v) for k, v in batch.items()}


def unwrap(model):
    return model.module if isinstance(model, DistributedDataParallel) else model


# ----------------------------------------------------------------------------------------------
# Data


def build_data(cfg: dict, seed: int, needs_mel: bool, needs_audio: bool = False):
    """The corpus and the training set of ``cfg["data"]``. With the ``causal`` front end and no
    prior statistics yet, they are fitted on (up to 500 utterances of) the training split and
    stored in the config, so that checkpoints and exports carry them."""
    data_cfg = DataConfig(**cfg.get("data", {}))
    data_cfg.needs_mel, data_cfg.needs_audio = needs_mel, needs_audio
    corpus = Corpus(data_cfg)
    frontend = fe.FrontEndConfig(**data_cfg.frontend)
    if needs_mel and frontend.type == "log_mel" and frontend.normalization == "causal" and not frontend.prior_mean:
        utts = corpus.split("train")[:500]
        logmels = [fe.log_mel(torch.from_numpy(corpus.load_audio(u.id)), frontend) for u in utts]
        data_cfg.frontend = fe.fit_causal_prior(logmels, frontend).to_dict()
    cfg["data"] = data_cfg.to_dict()  # resolved (styles, fps, …) for the checkpoint
    train = MotionDataset(corpus, "train", train=True, seed=seed)
    return corpus, train


class EpochLoader:
    """Deterministic batches: a permutation per epoch from ``seed + epoch``, sharded over ranks
    (as DistributedSampler: padded to a multiple of the world size, rank r takes r, r+W, …)."""

    def __init__(self, dataset, batch_size: int, seed: int, ctx: Context):
        self.dataset, self.batch_size, self.seed, self.ctx = dataset, batch_size, seed, ctx

    def batches(self, epoch: int):
        self.dataset.set_epoch(epoch)
        g = torch.Generator().manual_seed(self.seed + epoch)
        order = torch.randperm(len(self.dataset), generator=g).tolist()
        w = self.ctx.world
        total = int(math.ceil(len(order) / w)) * w
        order = (order + order[: total - len(order)])[self.ctx.rank :: w]
        for i in range(0, len(order), self.batch_size):
            idx = order[i : i + self.batch_size]
            yield collate([self.dataset[j] for j in idx])

    def steps_per_epoch(self):
        per_rank = int(math.ceil(len(self.dataset) / self.ctx.world))
        return int(math.ceil(per_rank / self.batch_size))


# ----------------------------------------------------------------------------------------------
# Checkpoints and logs


def save_checkpoint(path: Path, **state):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


class Log:
    def __init__(self, out_dir: Path, ctx: Context):
        self.ctx = ctx
        self.path = out_dir / "log.jsonl"
        self.t0 = time.time()

    def write(self, record: dict):
        if not self.ctx.is_main:
            return
        record = {"time_s": round(time.time() - self.t0, 2), **record}
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
        print(" ".join(f"{k}={v:.5g}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items()), flush=True)


def lr_at(step: int, tc: TrainConfig) -> float:
    if tc.warmup_steps and step < tc.warmup_steps:
        return tc.lr * (step + 1) / tc.warmup_steps
    if tc.lr_schedule == "cosine":
        p = (step - tc.warmup_steps) / max(1, tc.max_steps - tc.warmup_steps)
        return tc.lr * 0.5 * (1.0 + math.cos(math.pi * min(1.0, p)))
    return tc.lr


# ----------------------------------------------------------------------------------------------
# Loop


def scalar_stats(stats: dict) -> dict:
    return {k: float(v.detach()) for k, v in stats.items() if torch.is_tensor(v) and v.numel() == 1}


@torch.no_grad()
def validate(model, dataset, ctx: Context, max_items: int) -> dict:
    """Mean scalar stats over up to ``max_items`` whole utterances of ``dataset`` (rank-sharded)."""
    if dataset is None or len(dataset) == 0:
        return {}
    m = unwrap(model)
    m.eval()
    sums, n = {}, 0
    for i in range(ctx.rank, min(len(dataset), max_items), ctx.world):
        batch = to_device(collate([dataset[i]]), ctx.device)
        _, stats = m(batch)
        for k, v in scalar_stats(stats).items():
            sums[k] = sums.get(k, 0.0) + v
        n += 1
    m.train()
    out = {}
    for k in sorted(sums):
        out[f"val_{k}"] = ctx.all_mean(sums[k] / max(n, 1))
    return out


def train_loop(model, cfg: dict, corpus, train_set, ctx: Context, out_dir: Path, resume: bool,
               after_step=None, extra_state=None):
    """Runs ``train.max_steps`` optimiser steps of ``model`` (whose forward returns
    ``(prediction, stats)`` with ``stats["loss"]``); writes ``checkpoint.pt`` (latest),
    ``step_<N>.pt`` every ``ckpt_every`` steps with ``keep_checkpoints``,
    ``best.pt`` (lowest validation loss, if validating) and ``log.jsonl`` to ``out_dir``."""
    tc = TrainConfig(**cfg.get("train", {}))
    seed = int(cfg.get("seed", 0))
    model.to(ctx.device)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=tc.lr, weight_decay=tc.weight_decay)
    step, epoch, best = 0, 0, float("inf")
    ckpt_path = out_dir / "checkpoint.pt"
    if resume and ckpt_path.exists():
        state = load_checkpoint(ckpt_path)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step, epoch, best = state["step"], state["epoch"], state.get("best", best)
        torch.set_rng_state(state["rng"])
    wrapped = DistributedDataParallel(model) if ctx.distributed else model
    loader = EpochLoader(train_set, tc.batch_size, seed, ctx)
    val_set = MotionDataset(corpus, tc.val_split, train=False) if tc.val_every else None
    log = Log(out_dir, ctx)
    wrapped.train()

    def checkpoint(path):
        if ctx.is_main:
            save_checkpoint(
                path, model=unwrap(wrapped).state_dict(), optimizer=opt.state_dict(), step=step, epoch=epoch,
                best=best, rng=torch.get_rng_state(), config=cfg, **(extra_state or {}),
            )

    per_epoch = loader.steps_per_epoch()
    running = {}
    while step < tc.max_steps:
        skip = step - epoch * per_epoch  # batches of this epoch already done (resume)
        for b_i, batch in enumerate(loader.batches(epoch)):
            if b_i < skip:
                continue
            if step >= tc.max_steps:
                break
            batch = to_device(batch, ctx.device)
            for group in opt.param_groups:
                group["lr"] = lr_at(step, tc)
            _, stats = wrapped(batch)
            opt.zero_grad(set_to_none=True)
            stats["loss"].backward()
            if tc.grad_clip:
                torch.nn.utils.clip_grad_norm_(params, tc.grad_clip)
            opt.step()
            if after_step is not None:
                after_step(unwrap(wrapped), step, batch, stats)
            step += 1
            for k, v in scalar_stats(stats).items():
                running[k] = running.get(k, 0.0) + v
            running["_n"] = running.get("_n", 0) + 1
            if step % tc.log_every == 0 or step == tc.max_steps:
                n = running.pop("_n")
                rec = {"step": step, "epoch": epoch, "lr": lr_at(step - 1, tc)}
                rec.update({k: ctx.all_mean(v / n) for k, v in sorted(running.items())})
                log.write(rec)
                running = {}
            if tc.val_every and (step % tc.val_every == 0 or step == tc.max_steps):  # the final model too
                val = validate(wrapped, val_set, ctx, tc.val_max_items)
                log.write({"step": step, **val})
                if val.get("val_loss", best) < best:
                    best = val["val_loss"]
                    checkpoint(out_dir / "best.pt")
            if step % tc.ckpt_every == 0:
                checkpoint(ckpt_path)
                if tc.keep_checkpoints:
                    checkpoint(out_dir / f"step_{step}.pt")
        else:
            epoch += 1
            continue
        break
    checkpoint(ckpt_path)
    ctx.barrier()
    return unwrap(wrapped)
