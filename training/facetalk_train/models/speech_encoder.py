"""Speech encoders of stage 2 (paper §3.2): audio → one feature vector per motion frame.

**LogMelSpeechEncoder** (the default, sized for 2 CPU cores): normalised log-mel at 100 Hz
(``features.py``) → ``FrameGather`` (a convolution with the fractional stride 100/fps, aligned with
the motion frames exactly) → ``input_proj`` + GELU → pre-norm transformer layers with a band
attention mask of bounded right context → ``norm``. Output ``[B, T, d_model]`` at the motion rate.

Alignment (``FrameGather``): motion frame ``i`` (time ``i/fps``) reads the ``K = window_frames`` mel
frames ``c_i + R − K + 1 .. c_i + R`` with ``c_i = (100·i) // fps`` and ``R = right_frames``,
flattened frame-major (``index = k·n_mels + m``, ``k`` from oldest to newest); indices outside
``0 .. M − 1`` read zeros. (``c_i`` is the mel frame that starts at or just before the motion
frame's time; mel frame ``k`` covers samples ``160k .. 160k + 400``.) Audio look-ahead of the
gather: ``10·R + 25`` ms past the motion frame's time.

Bounded right context: layer 0 attends keys ``i − left_context .. i + lookahead_frames``; layers
``1..`` attend ``i − left_context .. i`` (causal). The total look-ahead is therefore exactly
``lookahead_frames`` motion frames beyond the gather (``lookahead_frames = None`` makes every layer
bidirectional: the offline-only "unbounded" setting). Attention logits get a symmetric ALiBi
distance bias ``−m_h·|i − j|`` (no positional embedding, so no length limit). Output frame ``t`` is
therefore a function of audio up to ``t/fps + (10R + 25) ms + lookahead_frames/fps`` only:
streaming with that delay equals offline exactly (given the ``causal`` front-end normalisation).

Keys::

    speech_encoder.input_proj.{weight,bias}              [d, K·n_mels], [d]
    speech_encoder.layers.{i}.self_attn_norm / self_attn.{q,k,v,out}_proj / ffn_norm / ffn.linear{1,2}
    speech_encoder.norm.{weight,bias}

**Wav2Vec2SpeechEncoder**: wav2vec 2.0 with the Hugging Face ``Wav2Vec2Model`` tensor layout (so a
pretrained checkpoint loads by name), used as FaceFormer/CodeTalker do on VOCASET: the input is
normalised ``(x − mean)/sqrt(var + 1e-7)`` over the clip; the CNN features (≈50 Hz) are resampled
to the ``T`` motion frames by ``F.interpolate(mode='linear', align_corners=True)`` before
``feature_projection`` and the post-LN ``encoder``. It is bidirectional over the whole clip (not
streamable). Keys (under ``speech_encoder.``)::

    feature_extractor.conv_layers.{i}.conv.weight        [C_i, C_{i-1}, k_i]  (no bias by default)
    feature_extractor.conv_layers.0.layer_norm.{weight,bias}   (the GroupNorm, 'group' mode)
    feature_projection.layer_norm.{weight,bias}, feature_projection.projection.{weight,bias}
    encoder.pos_conv_embed.conv.{weight_g [1,1,k], weight_v [H, H/groups, k], bias}
    encoder.layer_norm.{weight,bias}
    encoder.layers.{i}.attention.{q,k,v,out}_proj.{weight,bias}
    encoder.layers.{i}.layer_norm / feed_forward.intermediate_dense / feed_forward.output_dense /
    encoder.layers.{i}.final_layer_norm
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..features import FEATURE_RATE, N_MELS
from .layers import LN_EPS, EncoderLayer, alibi_slopes, band_bias, key_padding_bias


# ----------------------------------------------------------------------------------------------
# Log-mel encoder


@dataclass
class LogMelEncoderConfig:
    type: str = "log_mel"
    n_mels: int = N_MELS
    fps: int = 30
    feature_rate: int = FEATURE_RATE
    window_frames: int = 8  # K: mel frames per motion frame
    right_frames: int = 2  # R: the newest mel frame read is c_i + R
    d_model: int = 128
    n_layers: int = 4
    n_heads: int = 4
    d_ff: int = 512
    lookahead_frames: int | None = 1  # motion frames of right context (None: unbounded)
    left_context: int | None = 150  # motion frames of left context per layer (None: unbounded)
    dropout: float = 0.1

    def to_dict(self):
        return asdict(self)

    def lookahead_ms(self) -> float | None:
        """Audio the encoder needs past a motion frame's time, in ms (None: unbounded)."""
        if self.lookahead_frames is None:
            return None
        gather = 1000.0 * (self.right_frames * 160 + 400) / 16000
        return gather + 1000.0 * self.lookahead_frames / self.fps


class FrameGather(nn.Module):
    """Mel ``[B, M, n_mels]`` → ``[B, T, K·n_mels]`` windows aligned with motion frames."""

    def __init__(self, window_frames: int, right_frames: int, fps: int, feature_rate: int = FEATURE_RATE):
        super().__init__()
        self.window_frames, self.right_frames = window_frames, right_frames
        self.fps, self.feature_rate = fps, feature_rate

    def indices(self, num_frames: int, device=None) -> torch.Tensor:
        """``[T, K]`` mel frame indices (may be negative or past the end: those read zeros)."""
        i = torch.arange(num_frames, device=device)
        c = torch.div(i * self.feature_rate, self.fps, rounding_mode="floor")
        start = c + self.right_frames - self.window_frames + 1
        return start[:, None] + torch.arange(self.window_frames, device=device)[None, :]

    def forward(self, mel, num_frames: int, offset: int = 0):
        """``offset``: index in ``mel`` of absolute mel frame 0 (a crop's left context)."""
        b, m, n = mel.shape
        idx = self.indices(num_frames, mel.device) + offset
        pad_left = max(0, -int(idx.min())) if num_frames else 0
        pad_right = max(0, int(idx.max()) + 1 - m) if num_frames else 0
        padded = F.pad(mel, (0, 0, pad_left, pad_right))
        out = padded[:, (idx + pad_left).reshape(-1)]
        return out.reshape(b, num_frames, self.window_frames * n)


class LogMelSpeechEncoder(nn.Module):
    input_kind = "mel"

    def __init__(self, cfg: LogMelEncoderConfig):
        super().__init__()
        self.cfg = cfg
        self.gather = FrameGather(cfg.window_frames, cfg.right_frames, cfg.fps, cfg.feature_rate)
        self.input_proj = nn.Linear(cfg.window_frames * cfg.n_mels, cfg.d_model)
        self.layers = nn.ModuleList(
            EncoderLayer(cfg.d_model, cfg.n_heads, cfg.d_ff, cfg.dropout) for _ in range(cfg.n_layers)
        )
        self.norm = nn.LayerNorm(cfg.d_model, eps=LN_EPS)
        self.register_buffer("slopes", alibi_slopes(cfg.n_heads), persistent=False)
        self.out_dim = cfg.d_model

    def layer_lookahead(self, layer: int) -> int | None:
        if self.cfg.lookahead_frames is None:
            return None
        return self.cfg.lookahead_frames if layer == 0 else 0

    def layer_bias(self, layer: int, t: int):
        return band_bias(t, t, self.slopes, self.layer_lookahead(layer), self.cfg.left_context)

    def forward(self, mel, num_frames: int, frame_lengths=None, input_lengths=None, mel_offset: int = 0):
        """``mel [B, M, n_mels]`` (zeros past each utterance's end) → ``[B, T, d_model]``."""
        x = F.gelu(self.input_proj(self.gather(mel, num_frames, mel_offset)))
        kp = key_padding_bias(frame_lengths, num_frames)
        for i, layer in enumerate(self.layers):
            bias = self.layer_bias(i, num_frames)[None]
            if kp is not None:
                bias = bias + kp
            x = layer(x, bias=bias)
        return self.norm(x)


# ----------------------------------------------------------------------------------------------
# wav2vec 2.0, Hugging Face layout


@dataclass
class Wav2Vec2Config:
    """Field names as in ``transformers.Wav2Vec2Config``; defaults are a small random model
    (``base()`` gives facebook/wav2vec2-base's sizes)."""

    type: str = "wav2vec2"
    fps: int = 30
    conv_dim: list = field(default_factory=lambda: [64, 64, 64, 64, 64, 64, 64])
    conv_kernel: list = field(default_factory=lambda: [10, 3, 3, 3, 3, 2, 2])
    conv_stride: list = field(default_factory=lambda: [5, 2, 2, 2, 2, 2, 2])
    conv_bias: bool = False
    feat_extract_norm: str = "group"
    hidden_size: int = 64
    num_hidden_layers: int = 2
    num_attention_heads: int = 4
    intermediate_size: int = 128
    num_conv_pos_embeddings: int = 16
    num_conv_pos_embedding_groups: int = 4
    layer_norm_eps: float = 1e-5
    do_normalize: bool = True
    normalize_eps: float = 1e-7
    hidden_dropout: float = 0.1

    @staticmethod
    def base(**kw):
        return Wav2Vec2Config(
            conv_dim=[512] * 7, hidden_size=768, num_hidden_layers=12, num_attention_heads=12,
            intermediate_size=3072, num_conv_pos_embeddings=128, num_conv_pos_embedding_groups=16, **kw,
        )

    def to_dict(self):
        return asdict(self)

    def lookahead_ms(self):
        return None


class _ConvLayer(nn.Module):
    def __init__(self, c_in, c_out, k, s, bias, group_norm):
        super().__init__()
        self.conv = nn.Conv1d(c_in, c_out, k, stride=s, bias=bias)
        if group_norm:
            self.layer_norm = nn.GroupNorm(c_out, c_out, affine=True)
        self.group_norm = group_norm

    def forward(self, x):
        x = self.conv(x)
        if self.group_norm:
            x = self.layer_norm(x)
        return F.gelu(x)


class _FeatureExtractor(nn.Module):
    def __init__(self, cfg: Wav2Vec2Config):
        super().__init__()
        assert cfg.feat_extract_norm == "group", "only the 'group' (base) layout is implemented"
        dims = [1] + list(cfg.conv_dim)
        self.conv_layers = nn.ModuleList(
            _ConvLayer(dims[i], dims[i + 1], cfg.conv_kernel[i], cfg.conv_stride[i], cfg.conv_bias, i == 0)
            for i in range(len(cfg.conv_dim))
        )

    def forward(self, x):  # [B, L] → [B, C, S]
        x = x[:, None]
        for layer in self.conv_layers:
            x = layer(x)
        return x


class _FeatureProjection(nn.Module):
    def __init__(self, cfg: Wav2Vec2Config):
        super().__init__()
        self.layer_norm = nn.LayerNorm(cfg.conv_dim[-1], eps=cfg.layer_norm_eps)
        self.projection = nn.Linear(cfg.conv_dim[-1], cfg.hidden_size)
        self.dropout = nn.Dropout(cfg.hidden_dropout)

    def forward(self, x):
        return self.dropout(self.projection(self.layer_norm(x)))


class _WeightNormConv(nn.Module):
    """Conv1d with weight norm over dim 2 stored as ``weight_g``/``weight_v`` (HF's legacy layout):
    ``w[:, :, k] = g[k]·v[:, :, k] / ‖v[:, :, k]‖``."""

    def __init__(self, hidden, kernel, groups):
        super().__init__()
        self.kernel, self.groups = kernel, groups
        self.weight_v = nn.Parameter(torch.randn(hidden, hidden // groups, kernel) / math.sqrt(hidden * kernel / groups))
        self.weight_g = nn.Parameter(self.weight_v.detach().norm(dim=(0, 1), keepdim=True).clone())
        self.bias = nn.Parameter(torch.zeros(hidden))

    def weight(self):
        return self.weight_g * self.weight_v / self.weight_v.norm(dim=(0, 1), keepdim=True)

    def forward(self, x):
        return F.conv1d(x, self.weight(), self.bias, padding=self.kernel // 2, groups=self.groups)


class _PosConvEmbed(nn.Module):
    def __init__(self, cfg: Wav2Vec2Config):
        super().__init__()
        self.conv = _WeightNormConv(cfg.hidden_size, cfg.num_conv_pos_embeddings, cfg.num_conv_pos_embedding_groups)
        self.remove = 1 if cfg.num_conv_pos_embeddings % 2 == 0 else 0

    def forward(self, x):  # [B, T, H]
        y = self.conv(x.transpose(1, 2))
        if self.remove:
            y = y[:, :, : -self.remove]
        return F.gelu(y).transpose(1, 2)


class _Attention(nn.Module):
    def __init__(self, cfg: Wav2Vec2Config):
        super().__init__()
        h = cfg.hidden_size
        self.n_heads = cfg.num_attention_heads
        self.d_head = h // self.n_heads
        self.q_proj, self.k_proj = nn.Linear(h, h), nn.Linear(h, h)
        self.v_proj, self.out_proj = nn.Linear(h, h), nn.Linear(h, h)

    def forward(self, x):
        b, t, h = x.shape

        def split(y):
            return y.view(b, t, self.n_heads, self.d_head).transpose(1, 2)

        q = split(self.q_proj(x)) * (self.d_head ** -0.5)
        attn = torch.softmax(q @ split(self.k_proj(x)).transpose(-1, -2), dim=-1)
        out = (attn @ split(self.v_proj(x))).transpose(1, 2).reshape(b, t, h)
        return self.out_proj(out)


class _FeedForward(nn.Module):
    def __init__(self, cfg: Wav2Vec2Config):
        super().__init__()
        self.intermediate_dense = nn.Linear(cfg.hidden_size, cfg.intermediate_size)
        self.output_dense = nn.Linear(cfg.intermediate_size, cfg.hidden_size)
        self.dropout = nn.Dropout(cfg.hidden_dropout)

    def forward(self, x):
        return self.dropout(self.output_dense(self.dropout(F.gelu(self.intermediate_dense(x)))))


class _EncoderLayer(nn.Module):
    """Post-LN: ``x = LN(x + MHA(x))``; ``x = LN_final(x + FFN(x))``."""

    def __init__(self, cfg: Wav2Vec2Config):
        super().__init__()
        self.attention = _Attention(cfg)
        self.dropout = nn.Dropout(cfg.hidden_dropout)
        self.layer_norm = nn.LayerNorm(cfg.hidden_size, eps=cfg.layer_norm_eps)
        self.feed_forward = _FeedForward(cfg)
        self.final_layer_norm = nn.LayerNorm(cfg.hidden_size, eps=cfg.layer_norm_eps)

    def forward(self, x):
        x = self.layer_norm(x + self.dropout(self.attention(x)))
        return self.final_layer_norm(x + self.feed_forward(x))


class _Encoder(nn.Module):
    def __init__(self, cfg: Wav2Vec2Config):
        super().__init__()
        self.pos_conv_embed = _PosConvEmbed(cfg)
        self.layer_norm = nn.LayerNorm(cfg.hidden_size, eps=cfg.layer_norm_eps)
        self.dropout = nn.Dropout(cfg.hidden_dropout)
        self.layers = nn.ModuleList(_EncoderLayer(cfg) for _ in range(cfg.num_hidden_layers))

    def forward(self, x):
        x = self.dropout(self.layer_norm(x + self.pos_conv_embed(x)))
        for layer in self.layers:
            x = layer(x)
        return x


class Wav2Vec2SpeechEncoder(nn.Module):
    input_kind = "audio"

    def __init__(self, cfg: Wav2Vec2Config):
        super().__init__()
        self.cfg = cfg
        self.feature_extractor = _FeatureExtractor(cfg)
        self.feature_projection = _FeatureProjection(cfg)
        self.encoder = _Encoder(cfg)
        self.out_dim = cfg.hidden_size

    def num_cnn_frames(self, num_samples: int) -> int:
        n = num_samples
        for k, s in zip(self.cfg.conv_kernel, self.cfg.conv_stride):
            n = (n - k) // s + 1
        return n

    def encode_one(self, samples, num_frames: int):
        """``samples [N]`` → ``[T, hidden]`` (``last_hidden_state`` resampled to T frames)."""
        x = samples[None]
        if self.cfg.do_normalize:
            x = (x - x.mean()) / torch.sqrt(x.var(unbiased=False) + self.cfg.normalize_eps)
        h = self.feature_extractor(x)  # [1, C, S]
        h = F.interpolate(h, size=num_frames, mode="linear", align_corners=True)
        return self.encoder(self.feature_projection(h.transpose(1, 2)))[0]

    def forward(self, audio, num_frames: int, frame_lengths=None, input_lengths=None, mel_offset: int = 0):
        """``audio [B, N]`` → ``[B, T, hidden]``; each item is encoded on its own length."""
        outs = []
        for b in range(audio.shape[0]):
            n = int(input_lengths[b]) if input_lengths is not None else audio.shape[1]
            t = int(frame_lengths[b]) if frame_lengths is not None else num_frames
            y = self.encode_one(audio[b, :n], t)
            outs.append(F.pad(y, (0, 0, 0, num_frames - t)))
        return torch.stack(outs)

    @staticmethod
    def hf_key_map(key: str) -> str:
        """Maps a key of a ``transformers`` checkpoint onto ours (weight-norm parametrization)."""
        key = key.removeprefix("wav2vec2.").removeprefix("audio_encoder.")
        return key.replace("parametrizations.weight.original0", "weight_g").replace(
            "parametrizations.weight.original1", "weight_v"
        )


def build_speech_encoder(cfg_dict: dict):
    kind = cfg_dict.get("type", "log_mel")
    if kind == "log_mel":
        cfg = LogMelEncoderConfig(**cfg_dict)
        return LogMelSpeechEncoder(cfg)
    if kind == "wav2vec2":
        cfg = Wav2Vec2Config(**cfg_dict)
        return Wav2Vec2SpeechEncoder(cfg)
    raise ValueError(f"unknown speech encoder {kind!r}")
