"""Export for the Rust runtime: ``model.safetensors`` + ``model.json``, byte-for-byte deterministic.

``model.safetensors``: float32 (``frontend.whisper.*``: float16), contiguous, tensor names = the
model's ``state_dict`` keys (sorted by the format), minus what inference never reads: the stage-1 encoder (``prior.encoder.*``) and the
codebook usage statistics (``prior.quantizer.usage``). Metadata: ``{"format": "pt"}`` only (the
format writes its metadata map in hash order, so a second entry would make the bytes vary).

``model.json`` (sorted keys, 2-space indent, trailing newline)::

    format            "facetalk-model", format_version 1
    system            two_stage | no_codebook | voca_style | vqvae (a stage-1 prior on its own)
    fps               motion frames per second
    motion_space      arkit52 | vertices
    motion_dim        52 or V·3
    motion_scale      model units per data unit (divide the output by it)
    blendshape_names  the 52 ARKit names in output order (arkit52), else null
    mouth_close       arkit52: "weight" or "seal_fraction" (the model's mouthClose output is the seal
                      fraction s; the weight is clip(s, 0, 1)·clip(jawOpen, 0, 1)), else null
    vertex_count      V (vertices), else null
    styles            style names; row i of style_embedding.weight is styles[i]
    frontend          the front end (features.FrontEndConfig; type log_mel, whisper or wav2vec2); a
                      whisper front end's encoder is in model.safetensors under ``frontend.whisper.``
                      (float16, as published; ``frontend.whisper.weights`` says so)
    lookahead         {encoder_frames, gather_right_frames, decoder_frames, total_ms}: audio needed
                      past a frame's time before it is final (the mel window of the gather, the
                      encoder's look-ahead, and the decoder's alignment window ``align_right``);
                      a whisper front end adds ``frontend_ms``, its frames' own look-ahead
    architecture      the model config (Stage2Config / VocaStyleConfig / VQVAEConfig fields),
                      with the speech encoder under "encoder" and the stage-1 prior under "prior";
                      "detectors" (or null): the floors of the frame detectors (``detectors.py``;
                      tensors ``detectors.weight [2, d_model]``, ``detectors.bias [2]``), an
                      arkit52 seal-fraction model only
    tensors           {file, sha256, count}
    training          {data_hash, seed, steps}

Usage: ``python -m facetalk_train.export CHECKPOINT OUT_DIR`` (a stage-2 or stage-1 checkpoint).
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from .arkit import ARKIT_NAMES
from .features import FrontEndConfig
from .models import VQVAE, VQVAEConfig, build_model
from .whisper import FEATURE_RATE as WHISPER_RATE
from .whisper import WhisperConfig, cached_encoder

FORMAT = "facetalk-model"
FORMAT_VERSION = 1
EXCLUDED_PREFIXES = ("prior.encoder.",)
EXCLUDED_KEYS = ("prior.quantizer.usage", "quantizer.usage")
WHISPER_PREFIX = "frontend.whisper."  # the frozen Whisper encoder of a ``whisper`` front end


def export_tensors(model: torch.nn.Module, keep_prior_encoder: bool = False) -> dict:
    out = {}
    for key, value in model.state_dict().items():
        if key in EXCLUDED_KEYS or (not keep_prior_encoder and key.startswith(EXCLUDED_PREFIXES)):
            continue
        out[key] = value.detach().to(torch.float32).contiguous().cpu().clone()
    return out


def gather_ms(info: dict, frontend: dict, right: int) -> float | None:
    """Look-ahead (ms) of the newest feature frame a gather ``right`` frames ahead reads: its mel
    window, or its 20 ms Whisper frames with the Whisper frame's own look-ahead (which goes into
    ``info["frontend_ms"]``)."""
    if frontend.get("type") == "whisper":
        own = info["frontend_ms"] = WhisperConfig(**frontend.get("whisper", {})).lookahead_ms()
        return None if own is None else own + 1000.0 * right / WHISPER_RATE
    return 10.0 * right + 25.0


def lookahead_info(architecture: dict, frontend: dict | None = None) -> dict:
    enc = architecture.get("encoder") or {}
    frontend = frontend or {}
    system = architecture.get("system")
    if system == "voca_style":
        right = architecture["right_frames"]
        info = {"encoder_frames": 0, "gather_right_frames": right, "decoder_frames": 0}
        info["total_ms"] = gather_ms(info, frontend, right)
        return info
    if enc.get("type", "log_mel") == "log_mel" and system != "vqvae":
        frames, right = enc.get("lookahead_frames", 1), enc.get("right_frames", 2)
        # frame i cross-attends audio frames up to i + align_right, each with the encoder's look-ahead
        decoder = architecture.get("align_right", 0)
        info = {"encoder_frames": frames, "gather_right_frames": right, "decoder_frames": decoder}
        gather = gather_ms(info, frontend, right)
        info["total_ms"] = None if frames is None or gather is None else (
            gather + 1000.0 * (frames + decoder) / architecture["fps"])
        return info
    return {"encoder_frames": None, "gather_right_frames": None, "decoder_frames": None, "total_ms": None}


def build_config(model, cfg: dict, styles: list, data_hash: str | None, steps: int | None,
                 interpolation: dict | None = None) -> dict:
    data = cfg.get("data", {})
    arch = model.cfg.to_dict() if hasattr(model, "cfg") else {}
    if isinstance(model, VQVAE):
        arch["system"] = "vqvae"
        arch.setdefault("fps", data.get("fps", 30))
    space = data.get("motion_space", "arkit52")
    motion_dim = arch["motion_dim"]
    if arch.get("detectors") and (space != "arkit52" or data.get("mouth_close") != "seal_fraction"):
        raise ValueError("frame detectors need an arkit52 model with mouth_close seal_fraction")
    enc = arch.get("encoder") or {}
    if enc.get("type") == "wav2vec2":
        frontend = {"type": "wav2vec2", "sample_rate": 16000, "do_normalize": enc.get("do_normalize", True),
                    "normalize_eps": enc.get("normalize_eps", 1e-7)}
    else:
        frontend = FrontEndConfig(**data.get("frontend", {})).to_dict()
        if frontend["type"] == "whisper":  # the frozen encoder's weights travel in model.safetensors
            frontend["whisper"] = dict(frontend["whisper"], weights=f"model.safetensors#{WHISPER_PREFIX}")
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "system": arch.get("system"),
        "fps": arch.get("fps", data.get("fps", 30)),
        "motion_space": space,
        "motion_dim": motion_dim,
        "motion_scale": data.get("motion_scale", 1.0),
        "blendshape_names": list(ARKIT_NAMES) if space == "arkit52" else None,
        "mouth_close": data.get("mouth_close", "weight") if space == "arkit52" else None,
        "vertex_count": motion_dim // 3 if space == "vertices" else None,
        "styles": list(styles),
        "frontend": frontend,
        "lookahead": lookahead_info(arch, frontend),
        "architecture": arch,
        "training": {"data_hash": data_hash, "seed": cfg.get("seed"), "steps": steps,
                     **({"interpolation": interpolation} if interpolation else {})},
    }


def dumps(obj) -> str:
    return json.dumps(obj, sort_keys=True, indent=2, ensure_ascii=False) + "\n"


def export(model, cfg: dict, out_dir, styles: list, data_hash: str | None = None, steps: int | None = None,
           keep_prior_encoder: bool = False, interpolation: dict | None = None) -> Path:
    """Writes ``model.safetensors`` and ``model.json`` to ``out_dir`` (``interpolation``: the
    sources and weight of a checkpoint made by ``facetalk_train.interpolate``, recorded under
    ``training``)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tensors = export_tensors(model, keep_prior_encoder)
    frontend = FrontEndConfig(**cfg.get("data", {}).get("frontend", {}))
    if frontend.type == "whisper":
        # float16: the precision the weights are published in, so exact
        encoder = cached_encoder(WhisperConfig(**frontend.whisper))
        for key, value in encoder.state_dict().items():
            tensors[WHISPER_PREFIX + key] = value.detach().to(torch.float16).contiguous().clone()
    weights = out_dir / "model.safetensors"
    # one metadata entry only: safetensors writes its metadata map in hash order
    save_file(tensors, weights, metadata={"format": "pt"})
    config = build_config(model, cfg, styles, data_hash, steps, interpolation)
    config["tensors"] = {
        "file": weights.name,
        "sha256": hashlib.sha256(weights.read_bytes()).hexdigest(),
        "count": len(tensors),
    }
    (out_dir / "model.json").write_text(dumps(config))
    return out_dir


def model_from_checkpoint(state: dict) -> torch.nn.Module:
    """The model of a loaded checkpoint (``engine.load_checkpoint``), in eval mode."""
    mc = state["model_config"]
    if "system" not in mc:  # a stage-1 checkpoint
        model = VQVAE(VQVAEConfig(**mc))
    else:
        prior = VQVAE(VQVAEConfig(**mc["prior"])) if mc["system"] == "two_stage" else None
        model = build_model(mc, prior)
    model.load_state_dict(state["model"])
    return model.eval()


def export_checkpoint(checkpoint, out_dir, keep_prior_encoder: bool = False) -> Path:
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    cfg = state["config"]
    model = model_from_checkpoint(state)
    return export(model, cfg, out_dir, state.get("styles", []), state.get("data_hash"), state.get("step"),
                  keep_prior_encoder, state.get("interpolation"))


def load_exported(directory):
    """(model in eval mode, config) from an exported directory; checks the tensor hash."""
    directory = Path(directory)
    config = json.loads((directory / "model.json").read_text())
    weights = directory / config["tensors"]["file"]
    digest = hashlib.sha256(weights.read_bytes()).hexdigest()
    if digest != config["tensors"]["sha256"]:
        raise ValueError(f"{weights}: sha256 {digest} does not match model.json")
    arch = dict(config["architecture"])
    if arch.get("system") == "vqvae":
        arch.pop("system")
        arch.pop("fps", None)
        model = VQVAE(VQVAEConfig(**arch))
    else:
        prior = VQVAE(VQVAEConfig(**arch["prior"])) if arch["system"] == "two_stage" else None
        model = build_model(arch, prior)
    state = {k: v for k, v in load_file(weights).items() if not k.startswith(WHISPER_PREFIX)}
    if config["frontend"].get("type") == "whisper":  # the weights spec is relative to the directory
        config["frontend"]["whisper"]["weights"] = f"{weights}#{WHISPER_PREFIX}"
    missing, unexpected = model.load_state_dict(state, strict=False)
    allowed = [k for k in missing if k in EXCLUDED_KEYS or k.startswith(EXCLUDED_PREFIXES)]
    if unexpected or len(allowed) != len(missing):
        raise ValueError(f"tensors do not fit: missing {sorted(set(missing) - set(allowed))}, unexpected {unexpected}")
    model.eval()
    return model, config


def main():
    parser = argparse.ArgumentParser(description="Export a checkpoint for the Rust runtime.")
    parser.add_argument("checkpoint")
    parser.add_argument("out_dir")
    parser.add_argument("--keep-prior-encoder", action="store_true", help="also export prior.encoder.*")
    args = parser.parse_args()
    print(export_checkpoint(args.checkpoint, args.out_dir, args.keep_prior_encoder))


if __name__ == "__main__":
    main()
