"""Audio → motion with a trained or exported model (the reference the Rust runtime must match)."""

from __future__ import annotations

import numpy as np
import torch

from . import features as fe
from .arkit import ARKIT_NAMES, decode_seal
from .detectors import apply as apply_detectors


def model_inputs(samples, config: dict, style: int = 0) -> dict:
    """The batch (of one) that ``model.generate`` reads for 16 kHz ``samples``, per the exported
    ``config``: normalised log-mel (or raw samples for wav2vec2), style, ``num_frames = N·fps // 16000``."""
    x = torch.as_tensor(np.asarray(samples, dtype=np.float32))
    batch = {"style": torch.tensor([style]), "num_frames": fe.num_motion_frames(x.numel(), config["fps"])}
    if config["frontend"]["type"] == "wav2vec2":
        batch["audio"] = x[None]
    else:
        batch["mel"] = fe.features(x, fe.FrontEndConfig(**config["frontend"]))[None]
    return batch


@torch.no_grad()
def animate(model, config: dict, samples, style: int = 0, record: bool = False):
    """Motion ``[T, D]`` in data units (ARKit weights — floored by the frame detectors where the
    model has them, the seal fraction decoded to the mouthClose weight — or vertex offsets from
    the template)."""
    batch = model_inputs(samples, config, style)
    out = model.generate(batch, batch["num_frames"], record=record)
    motion = out["motion"][0].numpy() / config.get("motion_scale", 1.0)
    if "detectors" in out:  # the frame detectors' floors (a seal-fraction arkit52 model)
        names = config.get("blendshape_names") or list(ARKIT_NAMES)
        motion = apply_detectors(motion, out["detectors"][0].numpy(), config["architecture"]["detectors"], names)
    if config.get("mouth_close") == "seal_fraction":
        motion = decode_seal(motion)
    return (motion, out, batch) if record else motion
