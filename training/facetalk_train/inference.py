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
    detections = out["detectors"][0].numpy() if "detectors" in out else None
    motion = data_units(out["motion"][0].numpy(), detections, config["architecture"].get("detectors"),
                        config.get("mouth_close"), config.get("motion_scale", 1.0),
                        config.get("blendshape_names") or list(ARKIT_NAMES))
    return (motion, out, batch) if record else motion


def data_units(motion, detections, detectors: dict | None, mouth_close: str | None, motion_scale: float = 1.0,
               names=ARKIT_NAMES):
    """The decoder's ``motion [T, D]`` (model units) in data units, as the Rust runtime's output
    stage makes them: divided by ``motion_scale``, floored by the frame detectors (``detections
    [T, 2]`` and the ``architecture.detectors`` floors, where the model has them), and a seal
    fraction decoded to the mouthClose weight (``mouth_close == "seal_fraction"``)."""
    motion = motion / motion_scale
    if detections is not None:
        motion = apply_detectors(motion, detections, detectors, names)
    return decode_seal(motion) if mouth_close == "seal_fraction" else motion
