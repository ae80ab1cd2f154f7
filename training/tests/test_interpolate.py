"""Weight interpolation between a checkpoint and its fine-tune (facetalk_train.interpolate)."""

import pytest
import torch

from facetalk_train.interpolate import interpolate, main


def states():
    base = {"w": torch.tensor([0.0, 2.0]), "n": torch.tensor([3])}
    tuned = {"w": torch.tensor([1.0, 4.0]), "n": torch.tensor([3])}
    return base, tuned


def test_interpolates_float_tensors_and_keeps_integer_ones():
    base, tuned = states()
    assert torch.equal(interpolate(base, tuned, 0.0)["w"], base["w"])
    assert torch.equal(interpolate(base, tuned, 1.0)["w"], tuned["w"])
    half = interpolate(base, tuned, 0.5)
    assert torch.allclose(half["w"], torch.tensor([0.5, 3.0]))
    assert torch.equal(half["n"], base["n"])


def test_refuses_checkpoints_that_do_not_match():
    base, tuned = states()
    with pytest.raises(ValueError, match="different tensors"):
        interpolate(base, {"w": tuned["w"]}, 0.5)
    with pytest.raises(ValueError, match="shape"):
        interpolate(base, {**tuned, "w": torch.zeros(3)}, 0.5)
    with pytest.raises(ValueError, match="non-float"):
        interpolate(base, {**tuned, "n": torch.tensor([4])}, 0.5)


def test_writes_one_checkpoint_per_alpha(tmp_path):
    base, tuned = states()
    meta = {"model_config": {"system": "two_stage"}, "config": {}, "step": 200, "optimizer": {}}
    torch.save({**meta, "model": base}, tmp_path / "base.pt")
    torch.save({**meta, "model": tuned}, tmp_path / "tuned.pt")
    main(["--base", str(tmp_path / "base.pt"), "--tuned", str(tmp_path / "tuned.pt"),
          "--alpha", "0.25,0.5", "--out", str(tmp_path / "out")])
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == ["alpha_0250.pt", "alpha_0500.pt"]
    state = torch.load(tmp_path / "out/alpha_0250.pt", weights_only=False)
    assert torch.allclose(state["model"]["w"], torch.tensor([0.25, 2.5]))
    assert state["interpolation"]["alpha"] == 0.25 and "optimizer" not in state
    with pytest.raises(SystemExit, match=r"\[0, 1\]"):
        main(["--base", "b", "--tuned", "t", "--alpha", "1.5", "--out", str(tmp_path)])
