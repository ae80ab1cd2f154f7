"""Stage 2: speech-driven motion synthesis (paper §3.2, eqs. 4–5), and the ``no_codebook`` ablation.

``M̂ = F(A, style)`` (eq. 4). The speech encoder gives one vector per motion frame, mapped by
``audio_feature_map`` to ``d_model``. An autoregressive transformer decoder (FaceFormer/CodeTalker)
reads, at step ``i``, the tokens ``x_j = motion_map(m_{j−1}) + style + PPE(j)`` for ``j ≤ i``
(``m_{−1} = 0``: the neutral face; ``style = style_embedding[s]``), with

- the periodic positional encoding ``PPE`` of period ``fps``;
- the biased causal self-attention mask ``−m_h·⌊(i − j)/fps⌋`` (ALiBi slopes for any head count,
  any length; optional ``self_attn_window`` of past frames);
- the alignment (memory) mask: frame ``i`` attends audio frame ``i`` only (configurable window).

``two_stage``: ``feat_map`` projects to code space ``[fq·zdim]`` per frame, the frozen stage-1
codebook quantizes each of the ``fq`` chunks (eq. 1) and the frozen causal prior decoder turns codes
into motion. Loss (eq. 5): ``λ1·L_reg + λ2·L_motion`` with ``L_reg = MSE(feat, Z_q(gt))`` (the
stage-1 quantized features of the ground truth) and ``L_motion = MSE(M̂, M)``; the gradient of
``L_motion`` reaches ``feat`` straight through the quantizer (as CodeTalker).
``no_codebook``: the same backbone, ``motion_head`` regresses motion directly; loss ``L_motion``.

Feedback during training (documented choice): ``teacher`` (CodeTalker): the inputs are the ground
truth shifted by one frame, so a whole sequence trains in one parallel pass — the only affordable
choice on 2 CPU cores, where FaceFormer's step-by-step autoregressive training costs T sequential
passes. ``two_pass`` (optional, against exposure bias): a first no-grad teacher-forced pass predicts
the motion, and the second pass, which is trained, feeds back those predictions shifted by one
frame. Unlike CodeTalker, training and inference feed the same first token (``motion_map(0) +
style``).

Inference (``generate``) is autoregressive with key/value caches, audio keys/values computed once,
and the causal prior decoder run one frame at a time — O(T), exact, no length limit.

Keys: ``speech_encoder.*``, ``audio_feature_map.{weight,bias}`` ``[d, d_enc]``,
``style_embedding.weight [n_styles, d]``, ``motion_map.{weight,bias}`` ``[d, D]``,
``decoder.layers.{i}.{self_attn_norm,self_attn,cross_attn_norm,cross_attn,ffn_norm,ffn}.*``,
``decoder.norm.*``; ``two_stage``: ``feat_map.weight [fq·zdim, d]`` (no bias), ``prior.quantizer.codebook``,
``prior.decoder.*`` (and ``prior.encoder.*``, training only); ``no_codebook``: ``motion_head.{weight,bias}``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F

from .layers import (
    LN_EPS,
    DecoderLayer,
    KVCache,
    alibi_slopes,
    alignment_bias,
    biased_causal_bias,
    length_mask,
    periodic_positional_encoding,
    zero_init_,
)
from .speech_encoder import build_speech_encoder
from .vqvae import VQVAE, VQVAEConfig


@dataclass
class Stage2Config:
    system: str = "two_stage"  # two_stage | no_codebook
    motion_dim: int = 52
    n_styles: int = 1
    fps: int = 30
    d_model: int = 128
    n_layers: int = 2
    n_heads: int = 4
    d_ff: int = 256
    period: int | None = None  # PPE and mask period; None: fps
    self_attn_window: int | None = None  # past frames the decoder attends (None: all)
    align_left: int = 0
    align_right: int = 0
    dropout: float = 0.1
    lambda_reg: float = 1.0
    lambda_motion: float = 1.0
    feedback: str = "teacher"  # teacher | two_pass
    encoder: dict = field(default_factory=lambda: {"type": "log_mel"})
    prior: dict | None = None  # VQVAEConfig fields (two_stage)
    # Frame detectors on the audio features (``detectors.DetectorsConfig`` fields; None: none):
    # ``{"seal": {"from", "to"}, "open": {"from", "to", "jaw_open"}}``.
    detectors: dict | None = None

    def to_dict(self):
        return asdict(self)

    @property
    def ppe_period(self):
        return self.period or self.fps


def masked_mse(pred, target, mask):
    """Mean squared error over the last axis, averaged over the frames of ``mask`` (bool, or
    float weights: a weighted mean)."""
    err = (pred - target).square().mean(-1)
    if mask is None:
        return err.mean()
    return (err * mask).sum() / mask.sum().clamp(min=1)


class Stage2Decoder(nn.Module):
    """The transformer decoder: ``layers`` and a final ``norm``."""

    def __init__(self, cfg: Stage2Config):
        super().__init__()
        self.layers = nn.ModuleList(
            DecoderLayer(cfg.d_model, cfg.n_heads, cfg.d_ff, cfg.d_model, cfg.dropout) for _ in range(cfg.n_layers)
        )
        self.norm = nn.LayerNorm(cfg.d_model, eps=LN_EPS)

    def forward(self, x, memory, self_bias, cross_bias):
        for layer in self.layers:
            x = layer(x, memory, self_bias=self_bias, cross_bias=cross_bias)
        return self.norm(x)


class SpeechToMotion(nn.Module):
    """Stage 2 (``two_stage``) or its ``no_codebook`` ablation."""

    def __init__(self, cfg: Stage2Config, prior: VQVAE | None = None):
        super().__init__()
        self.cfg = cfg
        enc_cfg = dict(cfg.encoder)
        enc_cfg.setdefault("fps", cfg.fps)
        self.speech_encoder = build_speech_encoder(enc_cfg)
        d = cfg.d_model
        self.audio_feature_map = nn.Linear(self.speech_encoder.out_dim, d)
        self.style_embedding = nn.Embedding(cfg.n_styles, d)
        self.motion_map = nn.Linear(cfg.motion_dim, d)
        self.decoder = Stage2Decoder(cfg)
        self.register_buffer("slopes", alibi_slopes(cfg.n_heads), persistent=False)
        if cfg.system == "two_stage":
            if prior is None:
                prior = VQVAE(VQVAEConfig(**cfg.prior))
            cfg.prior = prior.cfg.to_dict()
            assert prior.cfg.motion_dim == cfg.motion_dim
            self.prior = prior
            for p in self.prior.parameters():
                p.requires_grad_(False)
            self.prior.eval()
            self.feat_map = nn.Linear(d, prior.cfg.code_frame_dim, bias=False)
        elif cfg.system == "no_codebook":
            self.motion_head = zero_init_(nn.Linear(d, cfg.motion_dim))
        else:
            raise ValueError(f"unknown system {cfg.system!r}")
        if cfg.detectors is not None:
            # Row 0: P(lips sealed), row 1: P(open vowel), from one frame of audio features.
            self.detectors = nn.Linear(d, 2)

    def detect(self, audio_feat):
        """``[B, T, 2]`` probabilities of the frame detectors on ``audio_feat`` (``encode_audio``)."""
        return torch.sigmoid(self.detectors(audio_feat))

    def train(self, mode: bool = True):
        super().train(mode)
        if self.cfg.system == "two_stage":
            self.prior.eval()  # frozen: no dropout, no codebook usage updates
        return self

    # -- pieces -------------------------------------------------------------------------------

    def encode_audio(self, batch, num_frames: int):
        """Speech encoder + ``audio_feature_map``: ``[B, T, d]``."""
        kind = self.speech_encoder.input_kind
        inputs = batch[kind]
        a = self.speech_encoder(
            inputs,
            num_frames,
            frame_lengths=batch.get("lengths"),
            input_lengths=batch.get(f"{kind}_lengths"),
            mel_offset=batch.get("mel_offset", 0),
        )
        return self.audio_feature_map(a)

    def self_bias(self, q_pos, k_pos):
        return biased_causal_bias(q_pos, k_pos, self.slopes, self.cfg.ppe_period, self.cfg.self_attn_window)

    def cross_bias(self, q_pos, k_pos):
        return alignment_bias(q_pos, k_pos, self.cfg.align_left, self.cfg.align_right).to(self.slopes.device)

    def ppe(self, positions):
        return periodic_positional_encoding(positions, self.cfg.d_model, self.cfg.ppe_period).to(self.slopes.device)

    def tokens(self, prev_motion, style_ids):
        """Decoder inputs before PPE: ``motion_map(m_{j−1}) + style``; ``prev_motion [B, n, D]``."""
        return self.motion_map(prev_motion) + self.style_embedding(style_ids)[:, None, :]

    def head(self, h):
        """Decoder output ``[B, n, d]`` → (``feat [B, n·fq, zdim]`` or None, motion ``[B, n, D]``,
        indices or None) for a whole sequence."""
        if self.cfg.system == "no_codebook":
            return None, self.motion_head(h), None
        b, n, _ = h.shape
        pc = self.prior.cfg
        feat = self.feat_map(h).reshape(b, n * pc.face_quan_num, pc.zquant_dim)
        idx = self.prior.quantizer.nearest(feat)
        zq = self.prior.quantizer.lookup(idx)
        zq_st = feat + (zq - feat).detach()
        return feat, self.prior.decoder(zq_st), idx.reshape(b, n, pc.face_quan_num)

    def decode_teacher(self, audio_feat, prev_motion, style_ids):
        """One parallel pass with given feedback ``prev_motion`` (frames ``−1 .. T−2``)."""
        t = audio_feat.shape[1]
        x = self.tokens(prev_motion, style_ids) + self.ppe(t)[None]
        h = self.decoder(x, audio_feat, self.self_bias(t, t)[None], self.cross_bias(t, t)[None])
        return self.head(h)

    @staticmethod
    def shift(motion):
        return F.pad(motion, (0, 0, 1, 0))[:, :-1]

    # -- training -----------------------------------------------------------------------------

    def forward(self, batch):
        """Teacher-forced (or two-pass) training step: returns ``(motion [B, T, D], stats)``."""
        motion = batch["motion"]
        lengths = batch.get("lengths")
        b, t, _ = motion.shape
        mask = length_mask(lengths, t)
        a = self.encode_audio(batch, t)
        prev = self.shift(motion)
        if self.cfg.feedback == "two_pass":
            with torch.no_grad():
                _, first, _ = self.decode_teacher(a, prev, batch["style"])
            prev = self.shift(first.detach())
        elif self.cfg.feedback != "teacher":
            raise ValueError(f"unknown feedback {self.cfg.feedback!r}")
        feat, pred, idx = self.decode_teacher(a, prev, batch["style"])
        weight = batch.get("frame_weight")  # optional [B, T] per-frame loss weights (data.frame_weights)
        if weight is not None:
            mask = weight.to(motion.dtype) if mask is None else mask.to(motion.dtype) * weight.to(motion.dtype)
        l_motion = masked_mse(pred, motion, mask)
        stats = {"motion_loss": l_motion}
        if feat is not None:
            with torch.no_grad():
                _, zq_gt = self.prior.encode_indices(motion, lengths)
            code_mask = None if mask is None else mask.repeat_interleave(self.prior.cfg.face_quan_num, 1)
            l_reg = masked_mse(feat, zq_gt, code_mask)
            stats["reg_loss"] = l_reg
            stats["loss"] = self.cfg.lambda_reg * l_reg + self.cfg.lambda_motion * l_motion
            stats["indices"] = idx
        else:
            stats["loss"] = self.cfg.lambda_motion * l_motion
        return pred, stats

    # -- inference ----------------------------------------------------------------------------

    @torch.no_grad()
    def generate(self, batch, num_frames: int | None = None, record: bool = False):
        """Autoregressive inference with caches. ``batch`` holds the encoder input and ``style``;
        returns ``{"motion": [B, T, D]}`` (+ ``codes [B, T, fq]``, ``detectors [B, T, 2]`` for a
        model with frame detectors, applied to the output by ``detectors.apply``, and, with ``record``, the
        per-step intermediates ``audio_features``, ``decoder_input`` (before PPE),
        ``decoder_output``, ``features``)."""
        if num_frames is None:
            num_frames = int(batch["num_frames"])
        t_total = num_frames
        a = self.encode_audio(batch, t_total)
        style = batch["style"]
        b = a.shape[0]
        memory_kv = [layer.cross_attn.project_kv(a) for layer in self.decoder.layers]
        caches = [KVCache() for _ in self.decoder.layers]
        prior_state = self.prior.decoder.init_state(b, a.device) if self.cfg.system == "two_stage" else None
        prev = torch.zeros(b, self.cfg.motion_dim, device=a.device)
        out = {"motion": [], "codes": [], "decoder_input": [], "decoder_output": [], "features": []}
        cross_all = self.cross_bias(t_total, t_total)
        for i in range(t_total):
            tok = self.tokens(prev[:, None], style)
            x = tok + self.ppe([i])[None]
            self_bias = self.self_bias([i], i + 1)[None]
            cross_bias = cross_all[:, i : i + 1][None]
            for layer, cache, kv in zip(self.decoder.layers, caches, memory_kv):
                x = layer(x, self_bias=self_bias, cross_bias=cross_bias, cache=cache, memory_kv=kv)
            h = self.decoder.norm(x)
            if self.cfg.system == "two_stage":
                pc = self.prior.cfg
                feat = self.feat_map(h)[:, 0]  # [B, fq·zdim]
                idx = self.prior.quantizer.nearest(feat.reshape(b, pc.face_quan_num, pc.zquant_dim))
                zq = self.prior.quantizer.lookup(idx).reshape(b, -1)
                m = self.prior.decoder.step(zq, prior_state)
                out["codes"].append(idx)
                out["features"].append(feat)
            else:
                m = self.motion_head(h)[:, 0]
            out["motion"].append(m)
            if record:
                out["decoder_input"].append(tok[:, 0])
                out["decoder_output"].append(h[:, 0])
            prev = m
        result = {"motion": torch.stack(out["motion"], 1) if t_total else torch.zeros(b, 0, self.cfg.motion_dim)}
        if out["codes"]:
            result["codes"] = torch.stack(out["codes"], 1)
        if self.cfg.detectors is not None:
            result["detectors"] = self.detect(a)
        if record:
            result["audio_features"] = a
            for key in ("decoder_input", "decoder_output", "features"):
                if out[key]:
                    result[key] = torch.stack(out[key], 1)
        return result
