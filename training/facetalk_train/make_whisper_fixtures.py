"""Writes ``tests/fixtures/whisper/``: the reference implementation's output (the ``openai-whisper``
package) on a real recording, for the Rust port of ``whisper.py`` (``crates/infer/tests/whisper.rs``).

- ``io.safetensors`` (float32):
  ``audio [N]`` (``assets/samples/hello.wav``, 16 kHz);
  ``mel_head [H, 80]`` and ``mel_tail [80]``: the reference ``log_mel_spectrogram`` of the audio
  padded to 30 s (``pad_or_trim``), ``[3000, 80]``, whose frames ``H ..`` see only the padding's
  zeros and are all equal to ``mel_tail`` (checked here);
  ``hidden [F, 384]`` and ``hidden_frames [F]`` (as floats): the reference ``AudioEncoder(80, 1500,
  384, 6, 4)`` with the weights of the shipped model's front end (``--weights``, a
  ``WhisperConfig.weights`` spec; default ``assets/model/model.safetensors#frontend.whisper.``,
  so the fixture follows whatever encoder ships) on that mel, at the frames ``hidden_frames`` (the
  first 160, then every 8th);
- ``io.json``: the sizes, the sha256 of the encoder's tensors (names and float32 bytes, in name
  order) and the tolerances.

Deterministic: ``python -m facetalk_train.make_whisper_fixtures``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import torch
from safetensors.torch import save_file

from .data import load_audio
from .whisper import read_weights

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "tests" / "fixtures" / "whisper"
WEIGHTS = f"{ROOT / 'assets' / 'model' / 'model.safetensors'}#frontend.whisper."
AUDIO = ROOT / "assets" / "samples" / "hello.wav"
FIRST_FRAMES, STRIDE = 160, 8


@torch.no_grad()
def main():
    import whisper  # the reference implementation (openai-whisper)
    from whisper.model import AudioEncoder

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", default=WEIGHTS, help="FILE or FILE#PREFIX (default: the shipped model's)")
    parser.add_argument("--audio", type=Path, default=AUDIO)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    torch.set_num_threads(1)

    audio = torch.from_numpy(load_audio(args.audio)).to(torch.float32)
    mel = whisper.log_mel_spectrogram(whisper.pad_or_trim(audio))  # [80, 3000]
    mel = mel.t().contiguous()
    head = (audio.numel() + 200) // 160 + 1  # frame k reads samples 160k − 200 .. 160k + 200
    tail = mel[head]
    assert torch.equal(mel[head:], tail.expand_as(mel[head:])), "frames past the audio differ"

    weights_file, _, weights_prefix = args.weights.partition("#")
    state = {k: v for k, v in read_weights(args.weights).items() if k != "mel_filters"}
    digest = hashlib.sha256()
    for name in sorted(state):
        digest.update(name.encode() + b"\0" + state[name].contiguous().numpy().tobytes())
    encoder = AudioEncoder(80, 1500, 384, 6, 4)
    encoder.load_state_dict(state, strict=True)
    encoder.eval()
    hidden = encoder(mel.t()[None])[0]  # [1500, 384]
    frames = list(range(FIRST_FRAMES)) + list(range(FIRST_FRAMES, hidden.shape[0], STRIDE))

    args.out.mkdir(parents=True, exist_ok=True)
    tensors = {
        "audio": audio,
        "mel_head": mel[:head].contiguous(),
        "mel_tail": tail.contiguous(),
        "hidden": hidden[frames].contiguous(),
        "hidden_frames": torch.tensor(frames, dtype=torch.float32),
    }
    save_file(tensors, str(args.out / "io.safetensors"), metadata={"format": "pt"})
    meta = {
        "audio_file": args.audio.name,
        "num_samples": audio.numel(),
        "mel_frames": mel.shape[0],
        "mel_head_frames": head,
        "encoder_frames": hidden.shape[0],
        "weights": Path(weights_file).name + "#" + weights_prefix,
        "weights_sha256": digest.hexdigest(),
        "reference": f"openai-whisper {whisper.__version__}: audio.log_mel_spectrogram(audio.pad_or_trim(x)), "
                     "model.AudioEncoder(80, 1500, 384, 6, 4)",
        # hidden: the Rust kernels sum each product as one chain in input order (batch-invariant,
        # so streams equal offline runs); the attention's softmax and value sums over 1500 keys
        # are f64 there (f32 chains: 1.7e-4), leaving 2.3e-5 on values up to 13 (torch float32
        # is within 1.1e-5 of float64)
        "tolerance": {"mel": 1e-4, "hidden": 1e-4},
        "max_abs_hidden": float(hidden.abs().max()),
    }
    (args.out / "io.json").write_text(json.dumps(meta, sort_keys=True, indent=2) + "\n")
    size = sum(p.stat().st_size for p in args.out.iterdir())
    print(f"{args.out}: {size / 1024:.0f} KiB, max |hidden| {meta['max_abs_hidden']:.2f}")


if __name__ == "__main__":
    main()
