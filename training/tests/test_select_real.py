"""Which checkpoints select_real chooses among (facetalk_train.select_real.checkpoints)."""

import pytest

from facetalk_train.select_real import candidates, checkpoints, leximin


def touch(run, *names):
    run.mkdir(parents=True, exist_ok=True)
    for name in names:
        (run / name).write_bytes(b"")


def test_a_runs_checkpoints_by_step_then_best_and_latest(tmp_path):
    run = tmp_path / "stage2"
    touch(run, "step_1500.pt", "step_500.pt", "step_1000.pt", "best.pt", "checkpoint.pt", "log.jsonl")
    assert [label for label, _ in checkpoints(run)] == ["step_500", "step_1000", "step_1500", "best", "checkpoint"]


def test_several_runs_are_told_apart_by_their_names(tmp_path):
    a, b = tmp_path / "two_stage", tmp_path / "wise"
    touch(a, "step_1000.pt", "best.pt")
    touch(b, "alpha_0250.pt", "alpha_0750.pt")
    found = candidates([a, b])
    assert [label for label, _ in found] == ["two_stage/step_1000", "two_stage/best", "wise/alpha_0250",
                                             "wise/alpha_0750"]
    assert found[2][1] == b / "alpha_0250.pt"
    assert [label for label, _ in candidates([a])] == ["step_1000", "best"]  # one run: no prefix


def test_a_run_without_checkpoints_is_an_error_naming_it(tmp_path):
    touch(tmp_path / "empty", "log.jsonl")
    with pytest.raises(FileNotFoundError, match="empty"):
        checkpoints(tmp_path / "empty")


def test_the_worst_class_decides_then_the_next_and_a_missing_class_counts_as_zero():
    scores = {"bilabial_closure": 0.9, "open_vowel_opening": 0.7, "pause_rest": 0.95, "quiet_rest": 1.0}
    assert leximin(scores) == (0.7, 0.9, 0.95, 1.0)
    assert leximin({**scores, "quiet_rest": 0.4})[0] == 0.4  # a face that does not rest in silence loses
    assert leximin({**scores, "bilabial_closure": None})[0] == 0.0
    assert leximin({k: v for k, v in scores.items() if k != "quiet_rest"})[0] == 0.0
    # Equal worst classes: the second worst decides, whichever class it is.
    assert leximin({**scores, "bilabial_closure": 0.96}) > leximin(scores)
    assert leximin({**scores, "open_vowel_opening": 0.71}) > leximin({**scores, "bilabial_closure": 0.99})
