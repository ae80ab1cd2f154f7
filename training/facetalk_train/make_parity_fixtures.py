"""Writes the PyTorch fixtures of the Rust model parity tests to ``tests/fixtures/model/<case>/``.

Each case is a tiny random configuration exported exactly as a trained model would be
(``model.safetensors`` + ``model.json``, see ``export.py``), plus

- ``io.safetensors`` (float32): ``audio [N]`` (16 kHz input), the front end (``window [400]`` and
  ``mel_filters [80, 201]`` in ``tiny_two_stage`` only, ``logmel [M, 80]`` before normalisation, ``features [M, 80]`` after),
  ``encoder_output [T, d_enc]`` (speech encoder), ``audio_features [T, d]`` (after
  ``audio_feature_map``), per step ``decoder_input [T, d]`` (the fed-back token
  ``motion_map(m_{t−1}) + style``, before PPE), ``decoder_input_ppe [T, d]`` (after PPE),
  ``decoder_output [T, d]`` (after the final norm), and for ``two_stage`` ``code_features
  [T, fq·zdim]`` (``feat_map``), ``code_indices [T, fq]`` (as floats), ``code_margins [T, fq]``
  (distance to the second-nearest code minus the nearest), ``motion [T, D]`` (the decoder's output in
  model units), ``detectors [T, 2]`` (the frame detectors' probabilities, where the model has them)
  and ``output [T, D]`` (data units: floored by the detectors, the seal fraction decoded, as
  ``inference.animate`` returns it);
  wav2vec2 cases add ``cnn_features [S, C]`` and ``normalized_audio [N]``;
- ``io.json``: style index, frame counts, code indices as integers, the tolerances to test with.

Cases: ``tiny_two_stage`` (log-mel, utterance normalisation, look-ahead 1, decoder window),
``tiny_causal_no_codebook`` (causal normalisation, 3 heads (non-power-of-two slopes), look-ahead 2,
bounded left context, alignment window ±1, decoder self-attention window), ``tiny_wav2vec_two_stage``
(wav2vec 2.0 encoder in the HF layout), ``tiny_whisper_two_stage`` (a random Whisper front end,
``whisper.py``, with causal normalisation, a band of 6 past and 1 future frames and 40 positions,
which cycle within the clip, read at 50 Hz by the log-mel speech encoder; ``logmel`` is the
encoder's normalised log-mel, ``features`` its hidden states; a seal-fraction model with frame
detectors whose floors both act), and ``default_model`` (the shipped ``assets/model`` on
``assets/samples/hello.wav``; io files only). Deterministic: ``python -m facetalk_train.make_parity_fixtures``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import torch
from safetensors.torch import save_file

from . import features as fe
from . import whisper
from .export import dumps, export
from .inference import data_units
from .models import VQVAE, VQVAEConfig, build_model

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "tests" / "fixtures" / "model"

PRIOR = dict(motion_dim=52, hidden=32, encoder_layers=1, decoder_layers=2, n_heads=2, d_ff=48, conv_kernel=5,
             face_quan_num=2, zquant_dim=8, codebook_size=32, decoder_window=8, dropout=0.0)

CASES = {
    "tiny_two_stage": dict(
        system="two_stage", n_styles=3, d_model=32, n_layers=2, n_heads=4, d_ff=48, dropout=0.0,
        encoder=dict(type="log_mel", window_frames=8, right_frames=2, d_model=24, n_layers=2, n_heads=2, d_ff=40,
                     lookahead_frames=1, left_context=150, dropout=0.0),
        frontend=dict(normalization="utterance"), style=1, seconds=1.5,
    ),
    "tiny_causal_no_codebook": dict(
        system="no_codebook", n_styles=2, d_model=24, n_layers=2, n_heads=3, d_ff=40, dropout=0.0,
        self_attn_window=20, align_left=1, align_right=1,
        encoder=dict(type="log_mel", window_frames=6, right_frames=1, d_model=24, n_layers=3, n_heads=3, d_ff=32,
                     lookahead_frames=2, left_context=10, dropout=0.0),
        frontend=dict(normalization="causal", prior_frames=50.0), style=0, seconds=1.2,
    ),
    "tiny_wav2vec_two_stage": dict(
        system="two_stage", n_styles=2, d_model=32, n_layers=1, n_heads=4, d_ff=48, dropout=0.0,
        encoder=dict(type="wav2vec2", conv_dim=[16] * 7, hidden_size=24, num_hidden_layers=2, num_attention_heads=2,
                     intermediate_size=40, num_conv_pos_embeddings=8, num_conv_pos_embedding_groups=4,
                     hidden_dropout=0.0),
        frontend=None, style=1, seconds=1.0,
    ),
    "tiny_whisper_two_stage": dict(
        system="two_stage", n_styles=2, d_model=24, n_layers=1, n_heads=2, d_ff=32, dropout=0.0,
        self_attn_window=20,
        encoder=dict(type="log_mel", window_frames=4, right_frames=1, d_model=16, n_layers=2, n_heads=2, d_ff=24,
                     lookahead_frames=1, left_context=10, dropout=0.0, n_mels=16, feature_rate=50),
        frontend=dict(type="whisper", normalization="causal",
                      whisper=dict(n_mels=16, n_ctx=40, d_model=16, n_heads=2, n_layers=2, left_context=6,
                                   lookahead_frames=1)),
        prior=dict(PRIOR, hidden=16, decoder_layers=1, d_ff=24),
        detectors={"seal": {"from": 0.3, "to": 0.6}, "open": {"from": 0.4, "to": 0.7, "jaw_open": 0.3}},
        mouth_close="seal_fraction", style=1, seconds=1.0,
    ),
}

# Where the random Whisper encoders of the fixtures are written before export copies them into
# model.safetensors (as a trained model's front end is read from ``whisper.weights``); made on use.
_WHISPER_TMP: list[Path] = []


def test_audio(seconds: float, seed: int) -> torch.Tensor:
    """A deterministic 16 kHz test signal: a chirp, two tones, bursts of noise and a silent gap."""
    g = torch.Generator().manual_seed(seed)
    n = int(seconds * fe.SAMPLE_RATE)
    t = torch.arange(n, dtype=torch.float64) / fe.SAMPLE_RATE
    x = 0.3 * torch.sin(2 * math.pi * (150 * t + 400 * t * t))
    x += 0.1 * torch.sin(2 * math.pi * 1200 * t) * (t > 0.4)
    x += 0.05 * torch.randn(n, generator=g, dtype=torch.float64) * ((t * 5) % 1 < 0.3)
    x[(t > 0.25) & (t < 0.35)] = 0.0
    return x.to(torch.float32)


def randomise(model: torch.nn.Module, g: torch.Generator):
    """Perturbs LayerNorm/GroupNorm affine parameters and biases, and gives zero-initialised
    weights (the final motion projections) random values, so that every tensor matters."""
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("norm.weight") or ".layer_norm.weight" in name:
                p.copy_(1.0 + 0.2 * torch.randn(p.shape, generator=g))
            elif name.endswith(".bias"):
                p.copy_(0.1 * torch.randn(p.shape, generator=g))
            elif not p.any():
                p.copy_(torch.randn(p.shape, generator=g) / p.shape[-1] ** 0.5)


def random_whisper(fcfg: fe.FrontEndConfig, g: torch.Generator, seed: int) -> None:
    """A random Whisper encoder for ``fcfg.whisper`` (Slaney mel filters, a random positional
    embedding, perturbed norms and biases), rounded to float16 (what export stores, so the
    PyTorch run and the exported model hold the same values), written to a file that
    ``fcfg.whisper["weights"]`` then names."""
    from safetensors.torch import save_file as save

    wcfg = whisper.WhisperConfig(**fcfg.whisper)
    enc = whisper.WhisperEncoder(wcfg)
    with torch.no_grad():
        for name, p in enc.named_parameters():
            if name.endswith("ln.weight") or name.startswith("ln_post.weight"):
                p.copy_(1.0 + 0.2 * torch.randn(p.shape, generator=g))
            elif name.endswith(".bias"):
                p.copy_(0.1 * torch.randn(p.shape, generator=g))
            else:
                p.copy_(torch.randn(p.shape, generator=g) / (p[0].numel()) ** 0.5)
        enc.positional_embedding.copy_(0.5 * torch.randn(enc.positional_embedding.shape, generator=g))
        enc.mel_filters.copy_(torch.from_numpy(whisper.mel_filters_slaney(wcfg.n_mels)))
    state = {k: v.to(torch.float16).to(torch.float32).contiguous() for k, v in enc.state_dict().items()}
    if not _WHISPER_TMP:
        _WHISPER_TMP.append(Path(tempfile.mkdtemp(prefix="facetalk_whisper_fixture_")))
    path = _WHISPER_TMP[0] / f"whisper_{seed}.safetensors"
    save(state, str(path))
    fcfg.whisper = dict(wcfg.to_dict(), weights=str(path))


def code_margins(features: torch.Tensor, codebook: torch.Tensor) -> torch.Tensor:
    z = features.reshape(-1, codebook.shape[1]).double()
    d = torch.cdist(z, codebook.double()).square()
    top = d.topk(2, dim=1, largest=False).values
    return (top[:, 1] - top[:, 0]).float()


def model_batch(model, fcfg: fe.FrontEndConfig, audio: torch.Tensor, style: int) -> dict:
    """The batch of one that ``model.generate`` reads for ``audio``."""
    batch = {"style": torch.tensor([style]), "num_frames": fe.num_motion_frames(audio.numel(), 30)}
    if model.speech_encoder.input_kind == "mel":
        batch["mel"] = fe.features(audio, fcfg)[None]
    else:
        batch["audio"] = audio[None]
    return batch


@torch.no_grad()
def record(model, fcfg: fe.FrontEndConfig, audio: torch.Tensor, style: int, tables: bool = False,
           mouth_close: str = "weight"):
    """Every intermediate of one run of ``model`` on ``audio`` (the tensors of ``io.safetensors``)
    and the case's metadata (``io.json``)."""
    kind = model.speech_encoder.input_kind
    t = fe.num_motion_frames(audio.numel(), 30)
    batch = {"style": torch.tensor([style])}
    io = {"audio": audio}
    if kind == "mel":
        if tables:  # the fixed tables, once
            io["window"] = fe.hann_window().float()
            io["mel_filters"] = fe.mel_filterbank(fcfg).float()
        if fcfg.type == "whisper":  # the encoder's normalised log-mel, then its hidden states
            encoder = whisper.cached_encoder(whisper.WhisperConfig(**fcfg.whisper))
            io["logmel"] = whisper.log_mel(audio, encoder.mel_filters, fcfg.normalization)
            io["features"] = fe.features(audio, fcfg)
        else:
            logmel = fe.log_mel(audio, fcfg)
            io["logmel"] = logmel.float()
            io["features"] = fe.normalize(logmel, fcfg).float()
        batch["mel"] = io["features"][None]
    else:
        batch["audio"] = audio[None]
        x = audio[None]
        io["normalized_audio"] = ((x - x.mean()) / torch.sqrt(x.var(unbiased=False) + 1e-7))[0]
        io["cnn_features"] = model.speech_encoder.feature_extractor(io["normalized_audio"][None])[0].t().contiguous()
    out = model.generate(batch, t, record=True)
    if "detectors" in out:
        io["detectors"] = out["detectors"][0]
    detections = io["detectors"].numpy() if "detectors" in io else None
    io["output"] = torch.from_numpy(data_units(out["motion"][0].numpy(), detections, model.cfg.detectors, mouth_close))
    io["encoder_output"] = model.speech_encoder(batch[kind], t)[0]
    io["audio_features"] = out["audio_features"][0]
    io["decoder_input"] = out["decoder_input"][0]
    io["decoder_input_ppe"] = out["decoder_input"][0] + model.ppe(t)
    io["decoder_output"] = out["decoder_output"][0]
    io["motion"] = out["motion"][0]
    meta = {"style": style, "num_samples": audio.numel(), "num_frames": t,
            "tolerance": {"features": 1e-4, "activations": 1e-4, "motion": 1e-4}}
    if kind == "mel":
        meta["num_feature_frames"] = int(io["features"].shape[0])
    if getattr(model, "prior", None) is not None:
        io["code_features"] = out["features"][0]
        io["code_indices"] = out["codes"][0].float()
        margins = code_margins(out["features"][0], model.prior.quantizer.codebook).reshape(t, -1)
        io["code_margins"] = margins
        meta["code_indices"] = out["codes"][0].tolist()
        meta["distinct_codes"] = int(out["codes"].unique().numel())
        meta["min_code_margin"] = float(margins.min())
    return io, meta


def build_case(name: str, spec: dict, seed: int):
    spec = dict(spec)
    frontend_cfg = spec.pop("frontend")
    style = spec.pop("style")
    seconds = spec.pop("seconds")
    mouth_close = spec.pop("mouth_close", "weight")
    prior_cfg = spec.pop("prior", PRIOR)
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    prior = VQVAE(VQVAEConfig(**prior_cfg)) if spec["system"] == "two_stage" else None
    model = build_model(dict(spec, motion_dim=52, fps=30), prior)
    randomise(model, g)
    if model.cfg.detectors is not None:  # probabilities spread over the ramps
        with torch.no_grad():
            model.detectors.weight.mul_(4.0)
    model.eval()
    fcfg = fe.FrontEndConfig(**(frontend_cfg or {}))
    if fcfg.type == "whisper":
        random_whisper(fcfg, g, seed)
    elif fcfg.normalization == "causal":
        fcfg.prior_mean = (-8.0 + torch.randn(fcfg.n_mels, generator=g, dtype=torch.float64)).tolist()
        fcfg.prior_var = (4.0 + torch.rand(fcfg.n_mels, generator=g, dtype=torch.float64)).tolist()
    audio = test_audio(seconds, seed)
    if prior is not None:
        # A codebook on the scale of the decoder's code features, so that many codes are used.
        batch = model_batch(model, fcfg, audio, style)
        with torch.no_grad():
            feats = model.generate(batch, batch["num_frames"], record=True)["features"].reshape(-1, prior_cfg["zquant_dim"])
            scale = feats.std(0, keepdim=True)
            mean = feats.mean(0, keepdim=True)
            prior.quantizer.codebook.copy_(mean + scale * torch.randn(prior.quantizer.codebook.shape, generator=g))
    io, meta = record(model, fcfg, audio, style, tables=name == "tiny_two_stage", mouth_close=mouth_close)
    meta["case"] = name
    meta["mouth_close"] = mouth_close
    return model, fcfg, io, meta


def write_case(name: str, spec: dict, out_root: Path, seed: int) -> Path:
    for attempt in range(20):
        model, fcfg, io, meta = build_case(name, spec, seed + attempt)
        if "min_code_margin" not in meta or (meta["min_code_margin"] > 1e-3 and meta["distinct_codes"] >= 6):
            break
    else:
        raise RuntimeError(f"{name}: no seed gave well-separated codes")
    meta["seed"] = seed + attempt
    directory = out_root / name
    cfg = {"seed": meta["seed"], "data": {"motion_space": "arkit52", "fps": 30, "frontend": fcfg.to_dict(),
                                          "mouth_close": meta["mouth_close"]}}
    styles = [f"style{i}" for i in range(model.cfg.n_styles)]
    export(model, cfg, directory, styles, data_hash=None, steps=0)
    tensors = {k: v.detach().float().contiguous() for k, v in io.items()}
    save_file(tensors, directory / "io.safetensors", metadata={"format": "pt"})
    (directory / "io.json").write_text(dumps(meta))
    return directory


# What the default model's case keeps (the fixtures stay under 2 MB in all).
DEFAULT_CASE_TENSORS = ("audio", "features", "encoder_output", "audio_features", "code_features", "motion",
                        "output")


def write_default_case(model_dir: Path, wav: Path, out_root: Path) -> Path:
    """``default_model/{io.safetensors, io.json}``: the intermediates of the shipped model (``model_dir``,
    i.e. ``assets/model``) on ``wav`` in its ``neutral`` style (the CLI's default); the Rust test reads
    the model from the assets."""
    from .data import load_audio
    from .export import load_exported

    model, config = load_exported(model_dir)
    style = config["styles"].index("neutral") if "neutral" in config["styles"] else 0
    audio = torch.from_numpy(load_audio(wav))
    io, meta = record(model, fe.FrontEndConfig(**config["frontend"]), audio, style,
                      mouth_close=config.get("mouth_close") or "weight")
    meta["case"] = "default_model"
    meta["audio_file"] = wav.name
    meta["model_sha256"] = config["tensors"]["sha256"]
    directory = out_root / "default_model"
    directory.mkdir(parents=True, exist_ok=True)
    tensors = {k: io[k].detach().float().contiguous() for k in DEFAULT_CASE_TENSORS + ("detectors",) if k in io}
    save_file(tensors, directory / "io.safetensors", metadata={"format": "pt"})
    (directory / "io.json").write_text(dumps(meta))
    return directory


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(OUT))
    parser.add_argument("--seed", type=int, default=20261214)
    parser.add_argument("--default-model", default=str(ROOT / "assets" / "model"),
                        help="the shipped model's directory (its case is skipped when absent)")
    parser.add_argument("--default-audio", default=str(ROOT / "assets" / "samples" / "hello.wav"))
    parser.add_argument("--case", action="append", choices=sorted(CASES),
                        help="write only these cases (and not the default model's)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if not args.case and (Path(args.default_model) / "model.json").exists():
        d = write_default_case(Path(args.default_model), Path(args.default_audio), Path(args.out))
        print(f"{d}: {sum(p.stat().st_size for p in d.iterdir()) / 1024:.0f} KiB")
    for name, spec in CASES.items():
        if args.case and name not in args.case:
            continue
        d = write_case(name, spec, Path(args.out), args.seed)
        size = sum(p.stat().st_size for p in d.iterdir())
        print(f"{d}: {size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
