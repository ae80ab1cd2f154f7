"""Shared fixtures: the committed sample corpus and the animator binary (corpus generator tests),
and a tiny synthetic corpus (both layouts) with tiny model configs (training pipeline tests)."""

import os
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[2]
TRAINING = REPO / "training"
for path in (REPO, TRAINING):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

torch.set_num_threads(1)

from facetalk_train.synthetic import make_corpus  # noqa: E402

SAMPLE = REPO / "tests/fixtures/corpus"


def animator_or_skip():
    """The facetalk binary; in CI a missing binary is a failure, elsewhere a skip."""
    from training.corpus.animate import AnimatorMissing, find_binary
    try:
        return find_binary()
    except AnimatorMissing as e:
        if os.environ.get("CI") or os.environ.get("FACETALK_REQUIRE_ANIMATOR"):
            raise
        pytest.skip(str(e))


@pytest.fixture
def tmp(tmp_path):
    return tmp_path


TINY_PRIOR = dict(hidden=32, encoder_layers=1, decoder_layers=2, n_heads=2, d_ff=64, face_quan_num=2,
                  zquant_dim=8, codebook_size=32, decoder_window=12, dropout=0.0, vq_weight=0.01)
TINY_ENCODER = dict(type="log_mel", d_model=32, n_layers=2, n_heads=2, d_ff=64, lookahead_frames=1,
                    left_context=40, dropout=0.0)
TINY_STAGE2 = dict(d_model=32, n_layers=2, n_heads=4, d_ff=64, dropout=0.0, encoder=TINY_ENCODER)


@pytest.fixture(scope="session")
def corpus_dir(tmp_path_factory):
    return make_corpus(tmp_path_factory.mktemp("corpus") / "facetalk", n_speakers=3, n_sentences=8, seconds=2.0)


@pytest.fixture(scope="session")
def vocaset_dir(tmp_path_factory):
    return make_corpus(tmp_path_factory.mktemp("corpus") / "vocaset", n_speakers=3, n_sentences=2, seconds=1.0,
                       layout="vocaset")


@pytest.fixture(scope="session")
def trained(tmp_path_factory, corpus_dir):
    """Stage 1 and the three stage-2 systems trained for a few steps on the synthetic corpus."""
    from facetalk_train import train_stage1, train_stage2

    out = tmp_path_factory.mktemp("runs")
    train = {"batch_size": 4, "lr": 3e-3, "max_steps": 80, "log_every": 10, "restart_every": 20}
    s1 = {"seed": 0, "out_dir": str(out / "s1"), "data": {"root": str(corpus_dir), "crop_frames": 30},
          "model": TINY_PRIOR, "train": dict(train, max_steps=200, log_every=20)}
    train_stage1.main(s1)
    runs = {"stage1": out / "s1"}
    for system in ("two_stage", "no_codebook", "voca_style"):
        model = dict(TINY_STAGE2, system=system) if system != "voca_style" else {"system": system, "hidden": 64, "dropout": 0.0}
        cfg = {"seed": 0, "out_dir": str(out / system), "data": {"root": str(corpus_dir), "crop_frames": 30},
               "stage1_checkpoint": str(out / "s1" / "checkpoint.pt"), "model": model, "train": dict(train, max_steps=60)}
        train_stage2.main(cfg)
        runs[system] = out / system
    return runs
