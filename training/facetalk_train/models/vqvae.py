"""Stage 1: the VQ-VAE motion prior (paper §3.1, eqs. 1–3).

``M_{1:T}`` (ARKit-52 weights, or vertex offsets from the template, flattened to ``V·3``) →
encoder ``E`` → ``Z_e [B, T·fq, zdim]`` (``fq = face_quan_num`` codes per frame; chunk ``c`` of frame
``t`` is row ``t·fq + c``) → quantizer ``Q`` (eq. 1: nearest codebook entry by squared L2) →
``Z_q`` → decoder ``D`` → ``M̂_{1:T}`` (eq. 2). Loss (eq. 3):
``L = L_rec + β_vq·(‖sg(Z_e) − Z_q‖² + β·‖Z_e − sg(Z_q)‖²)`` with ``L_rec`` the per-frame L1 error,
``sg`` the stop-gradient and the straight-through estimator ``Z_e + sg(Z_q − Z_e)`` into the decoder.

The encoder (used in training only) is bidirectional. The decoder — the part that runs at inference
— is **causal**: a left-padded causal convolution, causal attention (ALiBi distance bias, optional
window of ``decoder_window`` past frames) and only per-frame LayerNorm (no normalisation over time).
So decoding frame ``t`` needs codes ``≤ t`` only and gives the same value whether the sequence is
decoded at once, as a prefix, or step by step with a key/value cache (``PriorDecoder.step``): exact
streaming and O(T) autoregressive inference. CodeTalker's decoder is bidirectional with
InstanceNorm over time, which forces a re-decode of the whole prefix at every step (O(T²)) and
changes past frames as the prefix grows.

Key names (``VQVAE.state_dict()``)::

    encoder.input_proj.{weight,bias}            [h, D], [h]
    encoder.conv.{weight,bias}                  [h, h, k], [h]   (zero 'same' padding)
    encoder.layers.{i}.self_attn_norm.{weight,bias}
    encoder.layers.{i}.self_attn.{q,k,v,out}_proj.{weight,bias}
    encoder.layers.{i}.ffn_norm.{weight,bias}
    encoder.layers.{i}.ffn.linear1.{weight,bias} / ffn.linear2.{weight,bias}
    encoder.norm.{weight,bias}
    encoder.output_proj.{weight,bias}           [fq·zdim, h]
    quantizer.codebook                          [K, zdim]
    decoder.input_proj.{weight,bias}            [h, fq·zdim]
    decoder.conv.{weight,bias}                  [h, h, k]        (causal: k−1 zeros on the left)
    decoder.layers.{i}.…                        (as the encoder's)
    decoder.norm.{weight,bias}
    decoder.output_proj.{weight,bias}           [D, h]

plus the training-only buffer ``quantizer.usage`` (not exported).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.distributed as dist
import torch.nn as nn
import torch.nn.functional as F

from .layers import (
    LN_EPS,
    CausalConv1d,
    EncoderLayer,
    KVCache,
    alibi_slopes,
    band_bias,
    biased_causal_bias,
    key_padding_bias,
    length_mask,
    zero_init_,
)


@dataclass
class VQVAEConfig:
    motion_dim: int = 52  # 52 ARKit weights, or V·3 vertex offsets
    hidden: int = 128
    encoder_layers: int = 2
    decoder_layers: int = 2
    n_heads: int = 4
    d_ff: int = 256
    conv_kernel: int = 5
    face_quan_num: int = 4  # codes per frame (fq)
    zquant_dim: int = 32  # code dimension (zdim)
    codebook_size: int = 256  # K
    beta: float = 0.25  # commitment weight
    # Weight of the whole VQ term (β of eq. 3). It must suit the motion's magnitude: the VQ terms
    # live on O(1) latents, L_rec on the data's units. ARKit weights (L1 ≈ 0.02): 1.0 collapsed
    # the prior to a constant output in our runs, 0.1 and 0.01 trained (0.01 best).
    vq_weight: float = 1.0
    decoder_window: int | None = 150  # past frames the causal decoder attends (None: all)
    leaky_slope: float = 0.2
    dropout: float = 0.1
    usage_decay: float = 0.99  # EMA of code usage, for dead-code restarts
    dead_code_threshold: float = 0.03  # EMA assignments per step below which a code is dead

    def to_dict(self):
        return asdict(self)

    @property
    def code_frame_dim(self):
        return self.face_quan_num * self.zquant_dim


class MotionEncoder(nn.Module):
    """``E``: motion ``[B, T, D]`` → ``Z_e [B, T·fq, zdim]`` (bidirectional)."""

    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        self.cfg = cfg
        h = cfg.hidden
        self.input_proj = nn.Linear(cfg.motion_dim, h)
        self.conv = nn.Conv1d(h, h, cfg.conv_kernel, padding=cfg.conv_kernel // 2)
        self.layers = nn.ModuleList(
            EncoderLayer(h, cfg.n_heads, cfg.d_ff, cfg.dropout) for _ in range(cfg.encoder_layers)
        )
        self.norm = nn.LayerNorm(h, eps=LN_EPS)
        self.output_proj = nn.Linear(h, cfg.code_frame_dim)
        self.register_buffer("slopes", alibi_slopes(cfg.n_heads), persistent=False)

    def forward(self, motion, lengths=None):
        b, t, _ = motion.shape
        mask = length_mask(lengths, t)
        x = F.leaky_relu(self.input_proj(motion), self.cfg.leaky_slope)
        if mask is not None:
            x = x * mask[..., None]
        x = F.leaky_relu(self.conv(x.transpose(1, 2)).transpose(1, 2), self.cfg.leaky_slope)
        if mask is not None:
            x = x * mask[..., None]
        bias = band_bias(t, t, self.slopes, None, None).to(x.device)[None]
        kp = key_padding_bias(lengths, t)
        if kp is not None:
            bias = bias + kp
        for layer in self.layers:
            x = layer(x, bias=bias)
        z = self.output_proj(self.norm(x))
        return z.reshape(b, t * self.cfg.face_quan_num, self.cfg.zquant_dim)


class VectorQuantizer(nn.Module):
    """Eq. 1: ``Q(z) = argmin_{e_i} ‖z − e_i‖²`` over ``codebook [K, zdim]`` (ties: lowest index)."""

    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        self.cfg = cfg
        k = cfg.codebook_size
        self.codebook = nn.Parameter(torch.empty(k, cfg.zquant_dim).uniform_(-1.0 / k, 1.0 / k))
        self.register_buffer("usage", torch.zeros(k))

    @torch.no_grad()
    def nearest(self, z):
        """Indices ``[...]`` of the nearest entries for ``z [..., zdim]``."""
        flat = z.reshape(-1, z.shape[-1])
        e = self.codebook
        dist2 = flat.square().sum(1, keepdim=True) - 2.0 * flat @ e.t() + e.square().sum(1)[None, :]
        return dist2.argmin(dim=1).reshape(z.shape[:-1])

    def lookup(self, indices):
        return F.embedding(indices, self.codebook)

    def forward(self, z, mask=None):
        """``z [B, N, zdim]``, ``mask [B, N]`` (valid rows) → (straight-through ``z_q``, indices,
        stats with ``codebook_loss``, ``commit_loss``, ``perplexity``, ``used_codes``)."""
        idx = self.nearest(z)
        zq = self.lookup(idx)
        if mask is None:
            mask = torch.ones(z.shape[:-1], dtype=torch.bool, device=z.device)
        w = mask[..., None].to(z.dtype)
        denom = w.sum().clamp(min=1.0) * z.shape[-1]
        codebook_loss = ((zq - z.detach()).square() * w).sum() / denom
        commit_loss = ((z - zq.detach()).square() * w).sum() / denom
        counts = torch.bincount(idx[mask], minlength=self.cfg.codebook_size).to(z.dtype)
        if self.training:
            with torch.no_grad():
                self.usage.mul_(self.cfg.usage_decay).add_(counts, alpha=1.0 - self.cfg.usage_decay)
        p = counts / counts.sum().clamp(min=1.0)
        perplexity = torch.exp(-(p * torch.log(p.clamp(min=1e-12))).sum())
        zq_st = z + (zq - z).detach()
        stats = {
            "codebook_loss": codebook_loss,
            "commit_loss": commit_loss,
            "perplexity": perplexity.detach(),
            "used_codes": (counts > 0).sum().detach(),
        }
        return zq_st, idx, stats

    @torch.no_grad()
    def restart_dead_codes(self, z, mask=None, generator: torch.Generator | None = None) -> int:
        """Re-initialises codes whose usage EMA fell below ``dead_code_threshold`` to random
        encoder outputs of this batch; under DDP, usage is averaged and rank 0's choice broadcast.
        Returns the number of restarted codes."""
        usage = self.usage.clone()
        distributed = dist.is_available() and dist.is_initialized()
        if distributed:
            dist.all_reduce(usage)
            usage /= dist.get_world_size()
        dead = usage < self.cfg.dead_code_threshold
        n_dead = int(dead.sum())
        if n_dead == 0:
            return 0
        flat = z.detach().reshape(-1, z.shape[-1])
        if mask is not None:
            flat = flat[mask.reshape(-1)]
        if flat.shape[0] == 0:
            return 0
        pick = torch.randint(0, flat.shape[0], (n_dead,), generator=generator).to(flat.device)
        new = self.codebook.data.clone()
        new[dead] = flat[pick]
        if distributed:
            dist.broadcast(new, 0)
        self.codebook.data.copy_(new)
        self.usage[dead] = self.cfg.dead_code_threshold * 2.0
        return n_dead


class PriorDecoder(nn.Module):
    """``D``: ``Z_q [B, T·fq, zdim]`` → motion ``[B, T, D]``, causal (see the module docstring)."""

    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        self.cfg = cfg
        h = cfg.hidden
        self.input_proj = nn.Linear(cfg.code_frame_dim, h)
        self.conv = CausalConv1d(h, h, cfg.conv_kernel)
        self.layers = nn.ModuleList(
            EncoderLayer(h, cfg.n_heads, cfg.d_ff, cfg.dropout) for _ in range(cfg.decoder_layers)
        )
        self.norm = nn.LayerNorm(h, eps=LN_EPS)
        self.output_proj = zero_init_(nn.Linear(h, cfg.motion_dim))
        self.register_buffer("slopes", alibi_slopes(cfg.n_heads), persistent=False)

    def self_bias(self, q_pos, k_pos):
        return biased_causal_bias(q_pos, k_pos, self.slopes, 1, self.cfg.decoder_window)

    def forward(self, zq):
        b, n, _ = zq.shape
        t = n // self.cfg.face_quan_num
        x = self.input_proj(zq.reshape(b, t, self.cfg.code_frame_dim))
        x = F.leaky_relu(self.conv(x), self.cfg.leaky_slope)
        bias = self.self_bias(t, t).to(x.device)[None]
        for layer in self.layers:
            x = layer(x, bias=bias)
        return self.output_proj(self.norm(x))

    # Streaming: one frame of codes at a time.
    def init_state(self, batch: int = 1, device=None):
        return {
            "t": 0,
            "conv": self.conv.init_state(batch, device),
            "caches": [KVCache() for _ in self.layers],
        }

    def step(self, zq_frame, state):
        """``zq_frame [B, fq·zdim]`` (frame ``t``'s codes, concatenated) → motion ``[B, D]``."""
        t = state["t"]
        x = self.input_proj(zq_frame)
        x, state["conv"] = self.conv.step(x, state["conv"])
        x = F.leaky_relu(x, self.cfg.leaky_slope)[:, None, :]
        bias = self.self_bias([t], t + 1).to(x.device)[None]
        for layer, cache in zip(self.layers, state["caches"]):
            x = layer(x, bias=bias, cache=cache)
        state["t"] = t + 1
        return self.output_proj(self.norm(x))[:, 0]


class VQVAE(nn.Module):
    """Stage 1: encoder, quantizer, causal decoder."""

    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = MotionEncoder(cfg)
        self.quantizer = VectorQuantizer(cfg)
        self.decoder = PriorDecoder(cfg)

    def code_mask(self, lengths, t):
        mask = length_mask(lengths, t)
        if mask is None:
            return None
        return mask.repeat_interleave(self.cfg.face_quan_num, dim=1)

    @torch.no_grad()
    def encode_indices(self, motion, lengths=None):
        """Code indices ``[B, T, fq]`` and quantized features ``[B, T·fq, zdim]`` of motion."""
        z = self.encoder(motion, lengths)
        idx = self.quantizer.nearest(z)
        return idx.reshape(motion.shape[0], motion.shape[1], -1), self.quantizer.lookup(idx)

    def forward(self, motion, lengths=None):
        """``motion [B, T, D]`` (or a batch dict with ``motion`` and ``lengths``) → ``(reconstruction
        [B, T, D], stats)``; ``stats["loss"]`` is eq. 3."""
        if isinstance(motion, dict):
            motion, lengths = motion["motion"], motion.get("lengths")
        b, t, _ = motion.shape
        z = self.encoder(motion, lengths)
        zq, idx, stats = self.quantizer(z, self.code_mask(lengths, t))
        recon = self.decoder(zq)
        mask = length_mask(lengths, t)
        err = (recon - motion).abs().mean(-1)
        rec_loss = err.mean() if mask is None else (err * mask).sum() / mask.sum().clamp(min=1)
        vq_loss = stats["codebook_loss"] + self.cfg.beta * stats["commit_loss"]
        stats.update(
            rec_loss=rec_loss,
            vq_loss=vq_loss,
            loss=rec_loss + self.cfg.vq_weight * vq_loss,
            indices=idx,
            z=z,
        )
        return recon, stats
