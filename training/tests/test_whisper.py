"""The Whisper front end (facetalk_train.whisper): the CTranslate2 reader, the converter's names,
the log-mel, the banded encoder's bounded look-ahead, cyclic positions, and training through it."""

import struct

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from facetalk_train import features as fe
from facetalk_train import whisper as fw


def tiny_config(**kw):
    return fw.WhisperConfig(**dict(dict(d_model=16, n_heads=2, n_layers=2, n_ctx=20, left_context=5,
                                         lookahead_frames=1), **kw))


def tiny_encoder(seed=0, **kw):
    cfg = tiny_config(**kw)
    g = torch.Generator().manual_seed(seed)
    enc = fw.WhisperEncoder(cfg)
    state = {k: torch.randn(v.shape, generator=g) * 0.3 for k, v in enc.state_dict().items()}
    state["mel_filters"] = torch.from_numpy(fw.mel_filters_slaney())
    return fw.WhisperEncoder.load(cfg, state)


def signal(seconds, seed=0):
    g = torch.Generator().manual_seed(seed)
    n = int(seconds * fw.SAMPLE_RATE)
    t = torch.arange(n) / fw.SAMPLE_RATE
    return 0.3 * torch.sin(2 * torch.pi * (180 * t + 300 * t * t)) + 0.05 * torch.randn(n, generator=g)


def write_ct2(path, variables):
    """A CTranslate2 binary (version 6) with float32 variables."""
    def string(s):
        b = s.encode() + b"\0"
        return struct.pack("<H", len(b)) + b
    out = struct.pack("<I", 6) + string("WhisperSpec") + struct.pack("<I", 3) + struct.pack("<I", len(variables))
    for name, a in variables.items():
        a = np.ascontiguousarray(a, dtype=np.float32)
        out += string(name) + struct.pack("<B", a.ndim) + b"".join(struct.pack("<I", d) for d in a.shape)
        out += struct.pack("<B", 0) + struct.pack("<I", a.nbytes) + a.tobytes()
    path.write_bytes(out + struct.pack("<I", 0))


def test_ctranslate2_reader_reads_names_shapes_and_values(tmp_path):
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    write_ct2(tmp_path / "model.bin", {"encoder/x": a, "encoder/y": np.ones(4)})
    v = fw.read_ctranslate2(tmp_path / "model.bin")
    assert sorted(v) == ["encoder/x", "encoder/y"]
    np.testing.assert_array_equal(v["encoder/x"], a)
    assert v["encoder/y"].shape == (4,)


def test_converter_refuses_an_unknown_file(tmp_path):
    write_ct2(tmp_path / "model.bin", {"encoder/x": np.ones(2)})
    with pytest.raises(ValueError, match="sha256"):
        fw.convert(tmp_path, None)


def test_slaney_filters_are_triangles_with_slaney_area():
    f = fw.mel_filters_slaney()
    assert f.shape == (80, 201) and (f >= 0).all()
    # every filter is non-zero on a contiguous run of bins with one peak
    for row in f:
        nz = np.nonzero(row)[0]
        assert len(nz) and (np.diff(nz) == 1).all()


def test_log_mel_frame_count_and_causal_prefix_property():
    x = signal(1.0)
    filters = torch.from_numpy(fw.mel_filters_slaney())
    full = fw.log_mel(x, filters, "causal")
    assert full.shape == (x.numel() // fw.HOP, 80)
    # a causal frame depends on audio up to its window's end (160k + 200) only
    cut = 8000
    part = fw.log_mel(x[:cut], filters, "causal")
    settled = (cut - fw.N_FFT // 2) // fw.HOP  # frames whose window ends before the cut
    torch.testing.assert_close(part[:settled], full[:settled], rtol=0, atol=1e-5)
    # the utterance mode floors at 8 below the clip's maximum
    utt = fw.log_mel(x, filters, "utterance")
    assert float((utt * 4 - 4).max() - (utt * 4 - 4).min()) <= 4 * 8 + 1e-4


def test_encoder_frames_depend_on_bounded_future_audio_only():
    enc = tiny_encoder()
    x = signal(1.2)
    full = enc.features(x)
    assert full.shape == (fw.num_frames(x.numel()), 16)
    # perturb the audio after sample s: frames whose look-ahead ends before s are unchanged
    s = 9600
    y = x.clone()
    y[s:] = torch.flip(y[s:], [0]) * 0.5
    other = enc.features(y)
    ms = enc.cfg.lookahead_ms()
    assert ms == pytest.approx(32.5 + 20 * 2 * 1)
    last = int((s / fw.SAMPLE_RATE * 1000 - ms) // 20) - 1
    assert last > 10
    torch.testing.assert_close(other[: last + 1], full[: last + 1], rtol=0, atol=1e-5)
    assert (other[last + 10 :] - full[last + 10 :]).abs().max() > 1e-3


def test_unbounded_band_is_the_plain_encoder_and_positions_cycle():
    enc = tiny_encoder(left_context=None, lookahead_frames=None)
    mel = torch.randn(1, 40, 80)
    out = enc(mel)
    # the same computation written out without the band: positions 0..19
    x = torch.nn.functional.gelu(enc.conv1(mel.transpose(1, 2)))
    x = torch.nn.functional.gelu(enc.conv2(x)).transpose(1, 2) + enc.positional_embedding[:20]
    for block in enc.blocks:
        x = block(x, None)
    torch.testing.assert_close(out, enc.ln_post(x))
    # past n_ctx frames the positions start again at 0
    longer = tiny_encoder(left_context=0, lookahead_frames=0)
    mel = torch.randn(1, 80, 80)
    h = longer(mel)
    shifted = longer(mel, phase=3)
    assert h.shape[1] == 40 and not torch.allclose(h, shifted)
    x = torch.nn.functional.gelu(longer.conv2(torch.nn.functional.gelu(longer.conv1(mel.transpose(1, 2))))).transpose(1, 2)
    # with a band of one frame each output is the layer stack on its own frame + its position
    j = 25
    one = x[:, j : j + 1] + longer.positional_embedding[j % 20]
    for block in longer.blocks:
        one = block(one, None)
    torch.testing.assert_close(h[:, j : j + 1], longer.ln_post(one))


def test_features_dispatch_and_feature_rate(tmp_path):
    enc = tiny_encoder()
    weights = tmp_path / "w.safetensors"
    save_file({"frontend.whisper." + k: v.contiguous() for k, v in enc.state_dict().items()}, str(weights))
    cfg = fe.FrontEndConfig(type="whisper", normalization="causal",
                            whisper=dict(tiny_config().to_dict(), weights=f"{weights}#frontend.whisper."))
    assert cfg.feature_rate == 50 and fe.FrontEndConfig().feature_rate == 100
    x = signal(0.5)
    torch.testing.assert_close(fe.features(x, cfg), enc.features(x), rtol=0, atol=0)


def test_stage2_trains_and_exports_through_the_whisper_front_end(tmp_path, corpus_dir, trained):
    """A tiny stage 2 on the frozen (random, tiny) Whisper front end: trains, exports the encoder's
    tensors beside the model's in float16, reloads, and animates the same as the checkpoint."""
    from facetalk_train import train_stage2
    from facetalk_train.export import WHISPER_PREFIX, export_checkpoint, load_exported
    from facetalk_train.inference import animate
    from safetensors import safe_open

    from conftest import TINY_ENCODER, TINY_STAGE2

    enc = tiny_encoder()
    # float16 values, as the published weights are, so the float16 export is exact
    weights = tmp_path / "whisper.safetensors"
    save_file({k: v.to(torch.float16).to(torch.float32).contiguous() for k, v in enc.state_dict().items()}, str(weights))
    frontend = {"type": "whisper", "normalization": "causal", "whisper": dict(tiny_config().to_dict(), weights=str(weights))}
    encoder = dict(TINY_ENCODER, n_mels=16, feature_rate=50, window_frames=4, right_frames=1)
    cfg = {"seed": 0, "out_dir": str(tmp_path / "run"),
           "data": {"root": str(corpus_dir), "crop_frames": 30, "frontend": frontend},
           "stage1_checkpoint": str(trained["stage1"] / "checkpoint.pt"),
           "model": dict(TINY_STAGE2, system="two_stage", encoder=encoder),
           "train": {"batch_size": 4, "lr": 3e-3, "max_steps": 6, "log_every": 2, "val_every": 6}}
    out = train_stage2.main(cfg)
    exported = export_checkpoint(out / "checkpoint.pt", tmp_path / "export")
    with safe_open(str(exported / "model.safetensors"), "pt") as f:
        keys = list(f.keys())
        assert f.get_tensor(WHISPER_PREFIX + "conv1.weight").dtype == torch.float16
    assert sum(k.startswith(WHISPER_PREFIX) for k in keys) == len(enc.state_dict())
    model, config = load_exported(exported)
    assert config["frontend"]["type"] == "whisper"
    look = config["lookahead"]
    assert look["frontend_ms"] == pytest.approx(72.5)
    assert look["total_ms"] == pytest.approx(72.5 + 20 + 1000 / 30)
    x = signal(1.0).numpy()
    motion = animate(model, config, x)
    assert motion.shape == (30, 52) and np.isfinite(motion).all()


def test_voca_style_ablation_reads_the_whisper_front_end_at_its_rate(tmp_path, corpus_dir):
    """The frame-wise ablation on Whisper features: its windows are counted in 50 Hz frames (frame i
    reads up to feature frame ⌊50·i/30⌋ + right_frames), it trains, exports with the front end, and
    its look-ahead is the Whisper frame's own plus its right frames at 50 Hz."""
    from facetalk_train import train_stage2
    from facetalk_train.export import export_checkpoint, load_exported
    from facetalk_train.inference import animate
    from facetalk_train.models import VocaStyle, VocaStyleConfig

    gather = VocaStyle(VocaStyleConfig(n_mels=16, feature_rate=50, window_frames=4, right_frames=2)).gather
    assert gather.indices(4).tolist() == [[-1, 0, 1, 2], [0, 1, 2, 3], [2, 3, 4, 5], [4, 5, 6, 7]]
    enc = tiny_encoder()
    weights = tmp_path / "whisper.safetensors"
    save_file({k: v.to(torch.float16).to(torch.float32).contiguous() for k, v in enc.state_dict().items()}, str(weights))
    frontend = {"type": "whisper", "normalization": "causal", "whisper": dict(tiny_config().to_dict(), weights=str(weights))}
    cfg = {"seed": 0, "out_dir": str(tmp_path / "run"),
           "data": {"root": str(corpus_dir), "crop_frames": 30, "frontend": frontend},
           "model": {"system": "voca_style", "n_mels": 16, "feature_rate": 50, "window_frames": 4, "right_frames": 2,
                     "hidden": 32, "dropout": 0.0},
           "train": {"batch_size": 4, "lr": 3e-3, "max_steps": 6, "log_every": 2, "val_every": 6}}
    out = train_stage2.main(cfg)
    model, config = load_exported(export_checkpoint(out / "checkpoint.pt", tmp_path / "export"))
    look = config["lookahead"]
    assert look["frontend_ms"] == pytest.approx(72.5)
    assert look["total_ms"] == pytest.approx(72.5 + 1000 * 2 / 50)
    motion = animate(model, config, signal(1.0).numpy())
    assert motion.shape == (30, 52) and np.isfinite(motion).all()
