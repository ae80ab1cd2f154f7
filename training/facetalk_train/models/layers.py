"""Building blocks shared by every model: attention with explicit q/k/v projections, pre-norm
transformer layers with an optional key/value cache, causal convolution, the masks and the periodic
positional encoding.

Conventions the Rust port relies on:

- Linear layers are ``nn.Linear`` (``weight`` is ``[out, in]``, ``y = x·Wᵀ + b``).
- Attention: ``q_proj``, ``k_proj``, ``v_proj``, ``out_proj`` (all with bias); heads are contiguous
  column blocks of the projections (head ``h`` = columns ``h·d_head .. (h+1)·d_head``); logits are
  scaled by ``1/sqrt(d_head)``; an additive float bias is added before the softmax. Blocked entries
  use ``NEG_INF`` (−1e9; exp() of it is exactly 0 in float32, so it equals −inf for any row with at
  least one open key).
- Layers are pre-norm: ``x = x + Attn(LN(x))``, ``x = x + FFN(LN(x))`` with LayerNorm eps 1e-5 and
  FFN ``linear2(GELU_erf(linear1(x)))``; a stack ends with a final ``norm``.
- Every mask is a function of query and key *positions*, so the same code gives the full matrix
  (offline) and a single row (one streaming step), for any length (no 600-frame limit).
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

NEG_INF = -1e9
LN_EPS = 1e-5


# ----------------------------------------------------------------------------------------------
# Head slopes, masks and positional encoding


def alibi_slopes(n_heads: int) -> torch.Tensor:
    """ALiBi head slopes for any head count, float32 ``[n_heads]``.

    For a power of two ``n``: ``m_h = 2^(−8(h+1)/n)``; with ``n = 4`` this is FaceFormer's
    ``[1/4, 1/16, 1/64, 1/256]``. Otherwise the slopes of the largest power of two ``c < n``
    followed by every other slope (even indices) of ``2c``, up to ``n`` in total.
    """

    def power_of_two(n):
        return [2.0 ** (-8.0 * (h + 1) / n) for h in range(n)]

    if n_heads & (n_heads - 1) == 0:
        slopes = power_of_two(n_heads)
    else:
        c = 2 ** int(math.floor(math.log2(n_heads)))
        slopes = power_of_two(c) + power_of_two(2 * c)[0::2][: n_heads - c]
    return torch.tensor(slopes, dtype=torch.float64).to(torch.float32)


def _positions(p, device=None) -> torch.Tensor:
    if isinstance(p, int):
        return torch.arange(p, device=device)
    return torch.as_tensor(p, device=device)


def biased_causal_bias(q_pos, k_pos, slopes: torch.Tensor, period: int, max_past: int | None = None):
    """FaceFormer's biased causal mask: ``[H, nq, nk]``.

    ``bias[h, i, j] = −m_h·⌊(i − j)/period⌋`` for ``0 ≤ i − j`` (and ``i − j ≤ max_past`` if set),
    ``NEG_INF`` otherwise. ``period = 1`` gives plain causal ALiBi.
    """
    q, k = _positions(q_pos, slopes.device), _positions(k_pos, slopes.device)
    dist = q[:, None] - k[None, :]
    allowed = dist >= 0
    if max_past is not None:
        allowed = allowed & (dist <= max_past)
    steps = torch.div(dist.clamp(min=0), period, rounding_mode="floor").to(torch.float32)
    bias = -slopes.to(torch.float32)[:, None, None] * steps[None]
    return torch.where(allowed[None], bias, torch.full_like(bias, NEG_INF))


def band_bias(q_pos, k_pos, slopes: torch.Tensor | None, lookahead: int | None, left_context: int | None):
    """Bounded-context mask with symmetric ALiBi distance bias: ``[H or 1, nq, nk]``.

    Key ``j`` is open for query ``i`` when ``i − left_context ≤ j ≤ i + lookahead`` (``None`` =
    unbounded on that side); the open entries get ``−m_h·|i − j|`` (0 when ``slopes`` is None).
    """
    device = None if slopes is None else slopes.device
    q, k = _positions(q_pos, device), _positions(k_pos, device)
    dist = k[None, :] - q[:, None]  # > 0: future key
    allowed = torch.ones_like(dist, dtype=torch.bool)
    if lookahead is not None:
        allowed &= dist <= lookahead
    if left_context is not None:
        allowed &= dist >= -left_context
    if slopes is None:
        bias = torch.zeros(1, *dist.shape, device=device)
    else:
        bias = -slopes.to(torch.float32)[:, None, None] * dist.abs().to(torch.float32)[None]
    return torch.where(allowed[None], bias, torch.full_like(bias, NEG_INF))


def alignment_bias(q_pos, k_pos, left: int = 0, right: int = 0):
    """Audio alignment (memory) mask ``[1, nq, nk]``: motion frame ``i`` sees audio frames
    ``i − left .. i + right`` (the default ``left = right = 0``: frame ``i`` only, as FaceFormer
    and CodeTalker on VOCASET)."""
    q, k = _positions(q_pos), _positions(k_pos)
    dist = k[None, :] - q[:, None]
    allowed = (dist >= -left) & (dist <= right)
    bias = torch.zeros(dist.shape)
    return torch.where(allowed, bias, torch.full_like(bias, NEG_INF))[None]


def key_padding_bias(lengths: torch.Tensor | None, nk: int):
    """``[B, 1, 1, nk]`` bias blocking keys at or beyond each sequence's length (None: no padding)."""
    if lengths is None:
        return None
    keys = torch.arange(nk, device=lengths.device)
    blocked = keys[None, :] >= lengths[:, None]
    bias = torch.zeros(blocked.shape, device=lengths.device)
    return bias.masked_fill(blocked, NEG_INF)[:, None, None, :]


def periodic_positional_encoding(positions, d_model: int, period: int) -> torch.Tensor:
    """FaceFormer's PPE for any positions: ``[n, d]``, float32 (computed in float64).

    ``pe[t, 2k] = sin((t mod p)·10000^(−2k/d))``, ``pe[t, 2k+1] = cos((t mod p)·10000^(−2k/d))``.
    """
    t = (_positions(positions) % period).to(torch.float64)[:, None]
    k2 = torch.arange(0, d_model, 2, dtype=torch.float64)
    freq = torch.exp(k2 * (-math.log(10000.0) / d_model))
    pe = torch.zeros(t.shape[0], d_model, dtype=torch.float64)
    pe[:, 0::2] = torch.sin(t * freq)
    pe[:, 1::2] = torch.cos(t * freq)[:, : d_model // 2]
    return pe.to(torch.float32)


def length_mask(lengths: torch.Tensor | None, t: int, device=None) -> torch.Tensor | None:
    """``[B, T]`` bool, True on valid frames."""
    if lengths is None:
        return None
    return torch.arange(t, device=lengths.device)[None, :] < lengths[:, None]


def zero_init_(linear: nn.Linear) -> nn.Linear:
    """Zeroes a final motion projection: the model starts at the neutral face and its first
    updates grow the useful directions. With the default init, outputs start at O(0.5) against
    motion of O(0.01–0.1) and the first steps shrink the whole output path, which left the
    stage-1 autoencoder on a constant-output plateau in our runs."""
    nn.init.zeros_(linear.weight)
    if linear.bias is not None:
        nn.init.zeros_(linear.bias)
    return linear


# ----------------------------------------------------------------------------------------------
# Attention, feed-forward, layers


class KVCache:
    """Keys and values of past positions for one attention module: ``[B, H, n, d_head]``."""

    def __init__(self):
        self.k = None
        self.v = None

    def append(self, k, v):
        self.k = k if self.k is None else torch.cat([self.k, k], dim=2)
        self.v = v if self.v is None else torch.cat([self.v, v], dim=2)
        return self.k, self.v

    def __len__(self):
        return 0 if self.k is None else self.k.shape[2]


class MultiHeadAttention(nn.Module):
    """Multi-head attention with explicit ``q_proj``/``k_proj``/``v_proj``/``out_proj``."""

    def __init__(self, d_model: int, n_heads: int, d_kv: int | None = None, dropout: float = 0.0):
        super().__init__()
        assert d_model % n_heads == 0, (d_model, n_heads)
        d_kv = d_kv or d_model
        self.n_heads = n_heads
        self.d_head = d_model // n_heads
        self.q_proj = nn.Linear(d_model, d_model)
        self.k_proj = nn.Linear(d_kv, d_model)
        self.v_proj = nn.Linear(d_kv, d_model)
        self.out_proj = nn.Linear(d_model, d_model)
        self.dropout = dropout

    def _split(self, x):
        b, n, _ = x.shape
        return x.view(b, n, self.n_heads, self.d_head).transpose(1, 2)

    def project_kv(self, memory):
        """Keys and values of ``memory`` ``[B, n, d_kv]``, split into heads."""
        return self._split(self.k_proj(memory)), self._split(self.v_proj(memory))

    def forward(self, x, memory=None, bias=None, cache: KVCache | None = None, kv=None):
        """``x [B, nq, d]``; keys/values from ``memory`` (default ``x``), from precomputed ``kv``,
        or, with ``cache``, the cache extended by this step's ``x``. ``bias`` broadcasts to
        ``[B, H, nq, nk]``."""
        q = self._split(self.q_proj(x))
        if kv is not None:
            k, v = kv
        else:
            k, v = self.project_kv(x if memory is None else memory)
            if cache is not None:
                k, v = cache.append(k, v)
        logits = (q @ k.transpose(-1, -2)) * (1.0 / math.sqrt(self.d_head))
        if bias is not None:
            logits = logits + bias
        attn = torch.softmax(logits, dim=-1)
        if self.training and self.dropout > 0:
            attn = F.dropout(attn, self.dropout)
        out = (attn @ v).transpose(1, 2).reshape(x.shape[0], x.shape[1], -1)
        return self.out_proj(out)


class FeedForward(nn.Module):
    """``linear2(GELU(linear1(x)))`` (exact erf GELU)."""

    def __init__(self, d_model: int, d_ff: int, dropout: float = 0.0):
        super().__init__()
        self.linear1 = nn.Linear(d_model, d_ff)
        self.linear2 = nn.Linear(d_ff, d_model)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x):
        return self.linear2(self.dropout(F.gelu(self.linear1(x))))


class EncoderLayer(nn.Module):
    """Pre-norm self-attention layer: ``self_attn_norm``, ``self_attn``, ``ffn_norm``, ``ffn``."""

    def __init__(self, d_model: int, n_heads: int, d_ff: int, dropout: float = 0.0):
        super().__init__()
        self.self_attn_norm = nn.LayerNorm(d_model, eps=LN_EPS)
        self.self_attn = MultiHeadAttention(d_model, n_heads, dropout=dropout)
        self.ffn_norm = nn.LayerNorm(d_model, eps=LN_EPS)
        self.ffn = FeedForward(d_model, d_ff, dropout)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, bias=None, cache: KVCache | None = None):
        x = x + self.dropout(self.self_attn(self.self_attn_norm(x), bias=bias, cache=cache))
        return x + self.dropout(self.ffn(self.ffn_norm(x)))


class DecoderLayer(nn.Module):
    """Pre-norm decoder layer: causal ``self_attn``, ``cross_attn`` to the audio, ``ffn`` (each
    with its ``*_norm``)."""

    def __init__(self, d_model: int, n_heads: int, d_ff: int, d_memory: int | None = None, dropout: float = 0.0):
        super().__init__()
        self.self_attn_norm = nn.LayerNorm(d_model, eps=LN_EPS)
        self.self_attn = MultiHeadAttention(d_model, n_heads, dropout=dropout)
        self.cross_attn_norm = nn.LayerNorm(d_model, eps=LN_EPS)
        self.cross_attn = MultiHeadAttention(d_model, n_heads, d_kv=d_memory, dropout=dropout)
        self.ffn_norm = nn.LayerNorm(d_model, eps=LN_EPS)
        self.ffn = FeedForward(d_model, d_ff, dropout)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, memory=None, self_bias=None, cross_bias=None, cache=None, memory_kv=None):
        x = x + self.dropout(self.self_attn(self.self_attn_norm(x), bias=self_bias, cache=cache))
        x = x + self.dropout(
            self.cross_attn(self.cross_attn_norm(x), memory=memory, bias=cross_bias, kv=memory_kv)
        )
        return x + self.dropout(self.ffn(self.ffn_norm(x)))


class CausalConv1d(nn.Conv1d):
    """Conv1d over time with ``kernel_size − 1`` zeros of left padding, on ``[B, T, C]``: output
    ``t`` depends on inputs ``t − k + 1 .. t`` only. Keys are those of ``nn.Conv1d``
    (``weight [C_out, C_in, k]``, ``bias``). ``step`` runs one frame with a state holding the last
    ``k − 1`` inputs (zeros at the start, exactly like the padding)."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int):
        super().__init__(c_in, c_out, kernel_size)

    def forward(self, x):
        x = F.pad(x.transpose(1, 2), (self.kernel_size[0] - 1, 0))
        return super().forward(x).transpose(1, 2)

    def init_state(self, batch: int, device=None):
        return torch.zeros(batch, self.in_channels, self.kernel_size[0] - 1, device=device)

    def step(self, x_t, state):
        """``x_t [B, C_in]`` → (``[B, C_out]``, new state)."""
        window = torch.cat([state, x_t[:, :, None]], dim=2)
        y = F.conv1d(window, self.weight, self.bias)[:, :, 0]
        return y, window[:, :, 1:]
