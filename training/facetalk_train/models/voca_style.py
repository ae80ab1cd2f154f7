"""The ``voca_style`` ablation: a one-stage, frame-wise model in the manner of VOCA.

Each motion frame is predicted from its own audio window (of log-mel frames, or of a Whisper front
end's hidden states: ``n_mels`` and ``feature_rate`` say which) alone — no temporal model, no feedback,
no codebook: ``FrameGather`` (the same alignment as the default speech encoder, with a wider
window) → ``layers.0`` Linear + GELU → ``+ style_embedding[s]`` → ``layers.1`` Linear + GELU →
``output_proj`` → motion. Loss: ``MSE`` on the motion plus ``velocity_weight`` × the MSE of the
frame-to-frame differences (VOCA's position + velocity terms).

Keys: ``layers.0.{weight,bias}`` ``[h, K·n_mels]``, ``style_embedding.weight [n_styles, h]``,
``layers.1.{weight,bias}`` ``[h, h]``, ``output_proj.{weight,bias}`` ``[D, h]``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..features import FEATURE_RATE, N_MELS
from .layers import length_mask, zero_init_
from .speech_encoder import FrameGather
from .stage2 import masked_mse


@dataclass
class VocaStyleConfig:
    system: str = "voca_style"
    motion_dim: int = 52
    n_styles: int = 1
    fps: int = 30
    n_mels: int = N_MELS  # feature width: 80 log-mel bands, or a Whisper front end's 384 dims
    feature_rate: int = FEATURE_RATE  # feature frames per second: log-mel 100, Whisper 50
    window_frames: int = 32  # 320 ms of audio per frame at 100 Hz (16 frames at 50 Hz)
    right_frames: int = 14  # centred on the motion frame (7 at 50 Hz)
    hidden: int = 256
    dropout: float = 0.1
    velocity_weight: float = 1.0

    def to_dict(self):
        return asdict(self)


class VocaStyle(nn.Module):
    def __init__(self, cfg: VocaStyleConfig):
        super().__init__()
        self.cfg = cfg
        self.gather = FrameGather(cfg.window_frames, cfg.right_frames, cfg.fps, cfg.feature_rate)
        self.layers = nn.ModuleList(
            [nn.Linear(cfg.window_frames * cfg.n_mels, cfg.hidden), nn.Linear(cfg.hidden, cfg.hidden)]
        )
        self.style_embedding = nn.Embedding(cfg.n_styles, cfg.hidden)
        self.output_proj = zero_init_(nn.Linear(cfg.hidden, cfg.motion_dim))
        self.dropout = nn.Dropout(cfg.dropout)

    def predict(self, mel, num_frames: int, style_ids, mel_offset: int = 0):
        x = F.gelu(self.layers[0](self.gather(mel, num_frames, mel_offset)))
        x = self.dropout(x + self.style_embedding(style_ids)[:, None, :])
        x = self.dropout(F.gelu(self.layers[1](x)))
        return self.output_proj(x)

    def forward(self, batch):
        motion = batch["motion"]
        t = motion.shape[1]
        mask = length_mask(batch.get("lengths"), t)
        pred = self.predict(batch["mel"], t, batch["style"], batch.get("mel_offset", 0))
        l_pos = masked_mse(pred, motion, mask)
        vel_mask = None if mask is None else mask[:, 1:] & mask[:, :-1]
        l_vel = masked_mse(pred[:, 1:] - pred[:, :-1], motion[:, 1:] - motion[:, :-1], vel_mask)
        return pred, {"motion_loss": l_pos, "velocity_loss": l_vel, "loss": l_pos + self.cfg.velocity_weight * l_vel}

    @torch.no_grad()
    def generate(self, batch, num_frames: int | None = None, record: bool = False):
        if num_frames is None:
            num_frames = int(batch["num_frames"])
        return {"motion": self.predict(batch["mel"], num_frames, batch["style"], batch.get("mel_offset", 0))}
