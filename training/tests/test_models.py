import pytest
import torch

from conftest import TINY_ENCODER, TINY_PRIOR, TINY_STAGE2
from facetalk_train.models import VQVAE, SpeechToMotion, Stage2Config, VQVAEConfig, Wav2Vec2Config, Wav2Vec2SpeechEncoder
from facetalk_train.models.layers import (
    NEG_INF, alibi_slopes, band_bias, biased_causal_bias, periodic_positional_encoding,
)
from facetalk_train.models.speech_encoder import FrameGather, LogMelEncoderConfig, LogMelSpeechEncoder


def test_slopes_and_biased_mask_match_faceformer():
    assert alibi_slopes(4).tolist() == [0.25, 0.0625, 0.015625, 0.00390625]
    s6 = alibi_slopes(6).tolist()
    assert s6[:4] == alibi_slopes(4).tolist() and s6[4:] == [2 ** -1, 2 ** -3]
    bias = biased_causal_bias(100, 100, alibi_slopes(4), period=30)
    row = bias[0, 65]
    assert row[0] == -0.5 and row[35] == -0.25 and row[36] == 0 and row[66] == NEG_INF
    big = biased_causal_bias([1499], 1500, alibi_slopes(4), period=30)  # no 600 limit
    assert big.shape == (4, 1, 1500) and big[3, 0, 0] == pytest.approx(-0.00390625 * 49)


def test_periodic_positional_encoding():
    pe = periodic_positional_encoding(100, 16, 30)
    assert torch.equal(pe[5], pe[35]) and torch.equal(pe[0], pe[90])
    assert pe[0, 0] == 0 and pe[0, 1] == 1


def test_band_bias():
    b = band_bias(10, 10, None, lookahead=2, left_context=3)[0]
    assert (b[5, 2:8] == 0).all() and b[5, 8] == NEG_INF and b[5, 1] == NEG_INF


def test_causal_prior_decoder_streaming_equals_offline():
    torch.manual_seed(0)
    vq = VQVAE(VQVAEConfig(**TINY_PRIOR)).eval()
    t = 40
    zq = vq.quantizer.lookup(torch.randint(0, 32, (1, t * 2)))
    full = vq.decoder(zq)
    prefix = vq.decoder(zq[:, : 17 * 2])
    assert torch.allclose(full[:, :17], prefix, atol=1e-6)
    state = vq.decoder.init_state(1)
    steps = torch.stack([vq.decoder.step(zq[:, 2 * i : 2 * i + 2].reshape(1, -1), state) for i in range(t)], 1)
    assert torch.allclose(steps, full, atol=1e-5)


def _encoder(lookahead):
    torch.manual_seed(1)
    cfg = LogMelEncoderConfig(**dict(TINY_ENCODER, lookahead_frames=lookahead, n_layers=3))
    return LogMelSpeechEncoder(cfg).eval()


@pytest.mark.parametrize("lookahead", [0, 1, 3])
def test_lookahead_is_exact(lookahead):
    enc = _encoder(lookahead)
    t, mel = 30, torch.randn(1, 120, 80)
    out = enc(mel, t)
    g = enc.gather
    for frame in (5, 17):
        last = frame + lookahead  # the last motion frame whose audio frame `frame` may see
        first_unseen = int(g.indices(last + 1)[last].max()) + 1
        changed = mel.clone()
        changed[:, first_unseen:] = torch.randn_like(changed[:, first_unseen:])
        assert torch.equal(enc(changed, t)[:, : frame + 1], out[:, : frame + 1])
        seen = mel.clone()
        seen[:, first_unseen - 1] += 1.0  # inside the look-ahead: it must matter
        assert not torch.allclose(enc(seen, t)[:, frame], out[:, frame])


def test_unbounded_encoder_sees_everything():
    enc = _encoder(None)
    mel = torch.randn(1, 120, 80)
    changed = mel.clone()
    changed[:, 90:] += 1.0  # audio of the last frames only
    assert not torch.allclose(enc(changed, 30)[:, 0], enc(mel, 30)[:, 0])


def test_lookahead_exact_from_audio_with_causal_frontend():
    from facetalk_train import features as fe

    cfg = fe.FrontEndConfig(normalization="causal")
    enc = _encoder(1)
    x = torch.randn(16000) * 0.1
    out = enc(fe.features(x, cfg)[None], 30)
    frame = 10  # needs audio up to 10/30 s + 45 ms + 1 frame
    cut = int(16000 * (frame / 30 + 0.045 + 1 / 30)) + 1
    y = x.clone()
    y[cut:] = torch.randn(16000 - cut)
    assert torch.equal(enc(fe.features(y, cfg)[None], 30)[:, : frame + 1], out[:, : frame + 1])


def test_frame_gather_alignment():
    g = FrameGather(window_frames=8, right_frames=2, fps=30)
    idx = g.indices(7)
    assert idx[0].tolist() == list(range(-5, 3))
    assert idx[3, -1] == 10 + 2 and idx[1, -1] == 3 + 2 and idx[2, -1] == 6 + 2
    mel = torch.arange(20.0)[None, :, None]
    got = g(mel, 7)[0]
    assert got[0, :5].tolist() == [0] * 5 and got[0, 5:].tolist() == [0, 1, 2]


@pytest.mark.parametrize("system", ["two_stage", "no_codebook"])
def test_generate_equals_parallel_pass(system):
    torch.manual_seed(2)
    prior = VQVAE(VQVAEConfig(**TINY_PRIOR)) if system == "two_stage" else None
    model = SpeechToMotion(Stage2Config(**dict(TINY_STAGE2, system=system, n_styles=2, self_attn_window=25)), prior).eval()
    mel = torch.randn(1, 200, 80)
    style = torch.tensor([1])
    out = model.generate({"mel": mel, "style": style}, 60)
    a = model.encode_audio({"mel": mel}, 60)
    _, motion, idx = model.decode_teacher(a, model.shift(out["motion"]), style)
    assert torch.allclose(motion, out["motion"], atol=1e-5)
    if system == "two_stage":
        assert torch.equal(idx, out["codes"])


def test_no_length_limit():
    model = SpeechToMotion(Stage2Config(**dict(TINY_STAGE2, system="no_codebook"))).eval()
    t = 700
    mel = torch.randn(1, t * 10 // 3 + 10, 80)
    with torch.no_grad():
        a = model.encode_audio({"mel": mel}, t)
        _, motion, _ = model.decode_teacher(a, torch.zeros(1, t, 52), torch.tensor([0]))
    assert motion.shape == (1, t, 52) and torch.isfinite(motion).all()


def test_quantizer_nearest_and_straight_through():
    torch.manual_seed(3)
    vq = VQVAE(VQVAEConfig(**TINY_PRIOR))
    q = vq.quantizer
    z = torch.randn(2, 10, 8, requires_grad=True)
    zq, idx, stats = q(z)
    brute = torch.cdist(z.detach().reshape(-1, 8), q.codebook.detach()).argmin(1).reshape(2, 10)
    assert torch.equal(idx, brute)
    assert torch.allclose(zq, q.codebook[idx], atol=1e-6)
    zq.sum().backward()
    assert torch.equal(z.grad, torch.ones_like(z))  # straight through
    assert stats["perplexity"] >= 1


def test_dead_code_restart():
    torch.manual_seed(4)
    vq = VQVAE(VQVAEConfig(**TINY_PRIOR)).train()
    z = torch.randn(1, 50, 8) * 5
    vq.quantizer.usage.zero_()
    vq.quantizer.usage[:3] = 1.0
    before = vq.quantizer.codebook.detach().clone()
    n = vq.quantizer.restart_dead_codes(z, generator=torch.Generator().manual_seed(0))
    after = vq.quantizer.codebook.detach()
    assert n == 29 and torch.equal(after[:3], before[:3])
    rows = z.reshape(-1, 8)
    assert all((rows == r).all(1).any() for r in after[3:])


def test_state_dict_keys_are_stable():
    model = SpeechToMotion(Stage2Config(**dict(TINY_STAGE2, system="two_stage")), VQVAE(VQVAEConfig(**TINY_PRIOR)))
    keys = set(model.state_dict())
    for k in [
        "speech_encoder.input_proj.weight", "speech_encoder.layers.1.self_attn.q_proj.weight",
        "speech_encoder.layers.0.ffn.linear1.weight", "speech_encoder.norm.weight", "audio_feature_map.weight",
        "style_embedding.weight", "motion_map.weight", "decoder.layers.0.self_attn.k_proj.bias",
        "decoder.layers.1.cross_attn.v_proj.weight", "decoder.layers.0.cross_attn_norm.weight",
        "decoder.norm.bias", "feat_map.weight", "prior.quantizer.codebook", "prior.decoder.conv.weight",
        "prior.decoder.layers.1.ffn.linear2.bias", "prior.decoder.output_proj.weight", "prior.encoder.input_proj.weight",
    ]:
        assert k in keys, k
    assert "feat_map.bias" not in keys and not any("slopes" in k for k in keys)


def test_wav2vec2_hf_layout():
    cfg = Wav2Vec2Config()
    enc = Wav2Vec2SpeechEncoder(cfg).eval()
    keys = set(enc.state_dict())
    for k in [
        "feature_extractor.conv_layers.0.conv.weight", "feature_extractor.conv_layers.0.layer_norm.weight",
        "feature_extractor.conv_layers.6.conv.weight", "feature_projection.layer_norm.bias",
        "feature_projection.projection.weight", "encoder.pos_conv_embed.conv.weight_g",
        "encoder.pos_conv_embed.conv.weight_v", "encoder.pos_conv_embed.conv.bias", "encoder.layer_norm.weight",
        "encoder.layers.1.attention.out_proj.bias", "encoder.layers.0.layer_norm.weight",
        "encoder.layers.0.feed_forward.intermediate_dense.weight", "encoder.layers.0.feed_forward.output_dense.bias",
        "encoder.layers.0.final_layer_norm.weight",
    ]:
        assert k in keys, k
    assert "feature_extractor.conv_layers.1.layer_norm.weight" not in keys
    assert not any(k.endswith("conv.bias") and "conv_layers" in k for k in keys)  # conv_bias=False
    assert enc.state_dict()["encoder.pos_conv_embed.conv.weight_g"].shape == (1, 1, cfg.num_conv_pos_embeddings)
    assert [enc.num_cnn_frames(n) for n in (16000, 80000)] == [49, 249]
    assert enc(torch.randn(1, 16000), 30).shape == (1, 30, cfg.hidden_size)
    assert Wav2Vec2SpeechEncoder.hf_key_map("wav2vec2.encoder.pos_conv_embed.conv.parametrizations.weight.original0") == \
        "encoder.pos_conv_embed.conv.weight_g"
