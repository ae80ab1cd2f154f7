import json

import numpy as np
import pytest

from facetalk_train.data import DataConfig
from facetalk_train.evaluate import (
    DEFAULT_TEST_SETS, Rig, closure_events, closure_hits, dynamics_score, evaluate, lip_errors, lip_gap, phone_events,
)
from facetalk_train.export import export_checkpoint


def test_lve_and_fdd_definitions():
    gt = np.zeros((2, 3, 3))
    pred = gt.copy()
    pred[0, 1] = [3, 4, 0]  # 5 mm on lip vertex 1 in frame 0
    pred[1, 2] = [0, 0, 1]  # 1 mm on lip vertex 2 in frame 1
    assert lip_errors(gt, pred, [1, 2]).tolist() == [5, 1]
    template = np.zeros((3, 3))
    v = np.zeros((4, 3, 3))
    v[:, 0, 0] = [0, 1, 0, 1]  # squared norm 0,1,0,1: std 0.5
    assert dynamics_score(v, template, [0]) == pytest.approx(0.5)
    assert dynamics_score(v, template, [0, 1]) == pytest.approx(0.25)


def test_bilabial_closure():
    upper, lower = [0, 1], [2, 3]
    verts = np.zeros((6, 4, 3))
    verts[:, 2:, 1] = -10.0
    verts[2:4, 2:, 1] = -0.2  # frames 2-3 closed
    gap = lip_gap(verts, upper, lower)
    assert gap[2] == pytest.approx(0.2) and gap[0] == pytest.approx(10.0)
    assert closure_events(gap, 1.0, 15) == [(2, 3)]
    assert closure_hits(gap, [(2, 3), (5, 5)], 1.0, 0) == [True, False]
    assert closure_hits(gap, [(4, 4)], 1.0, 1) == [True]  # within the tolerance
    assert phone_events([[0.1, 0.2, "M"], [0.2, 0.3, "aa"], {"start": 0.3, "end": 0.4, "phone": "b1"}], 30) == [(3, 5), (9, 11)]


def test_lip_gap_is_measured_to_the_lower_lip_line():
    # Upper vertices over a lower lip of two vertices 20 mm apart: touching everywhere, although the
    # middle upper vertex is 10 mm from the nearest lower vertex.
    verts = np.array([[[-10, 0, 0], [0, 0, 0], [10, 0, 0], [-10, 0, 0], [10, 0, 0]]], float)
    assert lip_gap(verts, [0, 1, 2], [3, 4])[0] == pytest.approx(0.0)
    verts[0, 3:, 1] = -3.0  # lower lip 3 mm down
    assert lip_gap(verts, [0, 1, 2], [3, 4])[0] == pytest.approx(3.0)
    assert lip_gap(verts, [0, 1, 2], [3])[0] == pytest.approx((np.hypot(0, 3) + np.hypot(10, 3) + np.hypot(20, 3)) / 3)


def test_ablations_json(trained, corpus_dir, tmp_path):
    systems = {s: export_checkpoint(trained[s] / "checkpoint.pt", tmp_path / s) for s in ("two_stage", "no_codebook", "voca_style")}
    regions = json.loads((corpus_dir / "regions.json").read_text())
    out = tmp_path / "results" / "ablations.json"
    res = evaluate(systems, DataConfig(root=str(corpus_dir), crop_frames=None), DEFAULT_TEST_SETS,
                   Rig.load(corpus_dir / "rig.npz"), regions, out=out, max_utterances=2)
    assert json.loads(out.read_text()) == res
    parallel = evaluate(systems, DataConfig(root=str(corpus_dir), crop_frames=None), DEFAULT_TEST_SETS,
                        Rig.load(corpus_dir / "rig.npz"), regions, out=None, max_utterances=2, jobs=2)
    assert parallel == res  # forked workers, one (test set, system) pair each
    assert set(res) == {"test_sentences", "test_voices"}
    for per_system in res.values():
        assert set(per_system) == {"two_stage", "no_codebook", "voca_style"}
        for metrics in per_system.values():
            assert set(metrics) == {"lve_mm", "lve_sq", "fdd", "bilabial_closure"}
            assert metrics["lve_mm"] > 0 and metrics["lve_sq"] > 0
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["counts"]["test_voices"]["two_stage"]["utterances"] == 2
    assert meta["systems"]["voca_style"]["motion_space"] == "arkit52"
    assert meta["systems"]["two_stage"]["steps"] == json.loads((tmp_path / "two_stage" / "model.json").read_text())["training"]["steps"]
    # the tiny encoder: right_frames 2, lookahead_frames 1 at 30 fps
    assert meta["systems"]["two_stage"]["lookahead_ms"] == pytest.approx(10 * 2 + 25 + 1000 / 30)


def test_prior_reconstruction_is_the_floor_of_its_two_stage_model(trained, corpus_dir, tmp_path):
    # The VQ-VAE reconstructs the ground truth it is given, so its lip error is below that of the
    # speech-driven model decoding through it; the results name it beside the systems.
    regions = json.loads((corpus_dir / "regions.json").read_text())
    systems = {"two_stage": export_checkpoint(trained["two_stage"] / "checkpoint.pt", tmp_path / "two_stage")}
    res = evaluate(systems, DataConfig(root=str(corpus_dir), crop_frames=None), DEFAULT_TEST_SETS,
                   Rig.load(corpus_dir / "rig.npz"), regions, out=tmp_path / "r.json", max_utterances=2,
                   priors={"prior": trained["stage1"] / "checkpoint.pt"})
    for per_system in res.values():
        assert 0 < per_system["prior"]["lve_mm"] < per_system["two_stage"]["lve_mm"]
    meta = json.loads((tmp_path / "r.meta.json").read_text())
    assert meta["systems"]["prior"] == {"motion_space": "arkit52", "prior_reconstruction": True}
