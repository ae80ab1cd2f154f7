import json

import pytest
import torch
from safetensors.torch import load_file

from facetalk_train.data import Corpus, DataConfig
from facetalk_train.export import export_checkpoint, load_exported
from facetalk_train.inference import animate


@pytest.mark.parametrize("system", ["two_stage", "no_codebook", "voca_style"])
def test_export_roundtrip_and_determinism(trained, corpus_dir, tmp_path, system):
    a = export_checkpoint(trained[system] / "checkpoint.pt", tmp_path / "a")
    b = export_checkpoint(trained[system] / "checkpoint.pt", tmp_path / "b")
    for name in ("model.safetensors", "model.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    cfg = json.loads((a / "model.json").read_text())
    assert cfg["format"] == "facetalk-model" and cfg["system"] == system and cfg["fps"] == 30
    assert cfg["motion_space"] == "arkit52" and len(cfg["blendshape_names"]) == 52
    assert cfg["styles"] == ["style0", "style1"] and len(cfg["training"]["data_hash"]) == 64
    tensors = load_file(a / "model.safetensors")
    assert all(t.dtype == torch.float32 for t in tensors.values())
    assert not any(k.startswith("prior.encoder.") or k.endswith("usage") for k in tensors)
    model, config = load_exported(a)
    ckpt = torch.load(trained[system] / "checkpoint.pt", weights_only=False)
    for k, v in tensors.items():
        assert torch.equal(ckpt["model"][k], v)
    # the rebuilt model gives the trained model's outputs exactly
    from facetalk_train.train_stage2 import build

    corpus = Corpus(DataConfig(root=str(corpus_dir)))
    prior = torch.load(trained["stage1"] / "checkpoint.pt", weights_only=False) if system == "two_stage" else None
    original = build(dict(ckpt["config"]), corpus, prior)
    original.load_state_dict(ckpt["model"])
    original.eval()
    audio = corpus.load_audio(corpus.split("test")[0].id)
    assert (animate(model, config, audio, 1) == animate(original, config, audio, 1)).all()


def test_export_rejects_a_tampered_file(trained, tmp_path):
    d = export_checkpoint(trained["no_codebook"] / "checkpoint.pt", tmp_path / "x")
    data = bytearray((d / "model.safetensors").read_bytes())
    data[-1] ^= 1
    (d / "model.safetensors").write_bytes(bytes(data))
    with pytest.raises(ValueError):
        load_exported(d)


def test_stage1_export(trained, tmp_path):
    d = export_checkpoint(trained["stage1"] / "checkpoint.pt", tmp_path / "vq")
    model, cfg = load_exported(d)
    assert cfg["system"] == "vqvae" and "quantizer.codebook" in load_file(d / "model.safetensors")


def test_lookahead_counts_the_decoder_alignment_window():
    from facetalk_train.export import lookahead_info

    arch = {"system": "two_stage", "fps": 30, "align_right": 1,
            "encoder": {"type": "log_mel", "lookahead_frames": 2, "right_frames": 1}}
    info = lookahead_info(arch)
    assert info["decoder_frames"] == 1
    assert abs(info["total_ms"] - (10.0 + 25.0 + 1000.0 * 3 / 30)) < 1e-9
    assert lookahead_info(dict(arch, encoder={"type": "log_mel", "lookahead_frames": None}))["total_ms"] is None


def test_export_of_an_interpolated_checkpoint_records_it(trained, tmp_path):
    from facetalk_train.interpolate import main as interpolate_main

    ckpt = trained["two_stage"] / "checkpoint.pt"
    interpolate_main(["--base", str(ckpt), "--tuned", str(ckpt), "--alpha", "0.25", "--out", str(tmp_path / "w")])
    d = export_checkpoint(tmp_path / "w/alpha_0250.pt", tmp_path / "x")
    record = json.loads((d / "model.json").read_text())["training"]["interpolation"]
    assert record == {"base": str(ckpt), "tuned": str(ckpt), "alpha": 0.25}
    # a checkpoint interpolated with itself is itself
    plain = export_checkpoint(ckpt, tmp_path / "plain")
    assert (d / "model.safetensors").read_bytes() == (plain / "model.safetensors").read_bytes()
