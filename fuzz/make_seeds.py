#!/usr/bin/env python3
"""Seed inputs of the fuzz targets (fuzz/fuzz_targets/*.rs).

    python3 fuzz/make_seeds.py seeds          # rewrites the committed fuzz/seeds/<target>/ (needs sox)
    python3 fuzz/make_seeds.py models DIR     # packs the model fixtures of tests/fixtures into DIR

The small seeds (audio, glTF, OBJ, phone timings, motions, resampler inputs) are committed; the
model seeds are packed at run time by scripts/fuzz.sh from the committed fixtures
(tests/fixtures/model, tests/fixtures/peers), which would otherwise be stored twice.
"""

import base64
import json
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SEEDS = ROOT / "fuzz" / "seeds"

# The audio target's first byte picks the extension hint: a.wav, a.flac, a.mp3, a.ogg, a.
HINTS = {".wav": 0, ".flac": 1, ".mp3": 2, ".ogg": 3}

# (file name, sox arguments before the output, effect arguments after it)
AUDIO = [
    ("pcm16_16k_mono.wav", ["-r", "16000", "-c", "1", "-b", "16"], ["synth", "0.05", "sine", "300"]),
    ("float_48k_stereo.wav", ["-r", "48000", "-c", "2", "-e", "floating-point", "-b", "32"],
     ["synth", "0.02", "sine", "300"]),
    ("u8_8k.wav", ["-r", "8000", "-c", "1", "-b", "8", "-e", "unsigned"], ["synth", "0.05", "sine", "300"]),
    ("pcm24_44k_6ch.wav", ["-r", "44100", "-c", "6", "-b", "24"], ["synth", "0.01", "sine", "300"]),
    ("mulaw_8k.wav", ["-r", "8000", "-c", "1", "-e", "mu-law"], ["synth", "0.05", "sine", "300"]),
    ("pcm16_192k.wav", ["-r", "192000", "-c", "1", "-b", "16"], ["synth", "0.005", "sine", "300"]),
    ("tone_22k.flac", ["-r", "22050", "-c", "1"], ["synth", "0.05", "sine", "300"]),
    ("tone_44k_stereo.ogg", ["-r", "44100", "-c", "2"], ["synth", "0.1", "sine", "300"]),
    ("tone_16k.mp3", ["-r", "16000", "-c", "1"], ["synth", "0.1", "sine", "300"]),
]


def write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)


def audio_seeds(out: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for name, before, after in AUDIO:
            file = Path(tmp) / name
            subprocess.run(["sox", "-n", *before, str(file), *after], check=True)
            write(out / name, bytes([HINTS[file.suffix]]) + file.read_bytes())
    # A WAV with a NaN and an infinity among float samples.
    samples = [0.0, 0.5, float("nan"), -0.5, float("inf"), 0.25] * 8
    data = struct.pack(f"<{len(samples)}f", *samples)
    fmt = struct.pack("<HHIIHH", 3, 1, 16000, 64000, 4, 32)
    riff = b"WAVE" + b"fmt " + struct.pack("<I", len(fmt)) + fmt + b"data" + struct.pack("<I", len(data)) + data
    write(out / "nan_float.wav", bytes([0]) + b"RIFF" + struct.pack("<I", len(riff)) + riff)


def resample_seeds(out: Path) -> None:
    for rate in [8000, 11025, 16000, 22050, 44100, 48000, 96000, 192000, 7]:
        chunks = bytes([1, 3, 200, 17, 5])
        samples = bytes((i * 37) % 256 for i in range(400))
        write(out / f"rate_{rate}", struct.pack("<I", rate) + chunks + b"\0" + samples)


def glb(document: dict, bin_chunk: bytes) -> bytes:
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    bin_chunk += b"\0" * (-len(bin_chunk) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    if bin_chunk:
        chunks += struct.pack("<I4s", len(bin_chunk), b"BIN\0") + bin_chunk
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def head_document(sparse: bool, names: list[str], with_animation: bool) -> tuple[dict, bytes]:
    """A two-triangle "face" with morph targets named `names` (the second one sparse if asked)."""
    positions = [0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0]
    indices = [0, 1, 2, 1, 3, 2]
    jaw = [0, -0.2, 0, 0, -0.2, 0, 0, 0, 0, 0, 0, 0]
    buf = bytearray()
    views, accessors = [], []

    def add(data: bytes, target: int | None = None) -> int:
        views.append({"buffer": 0, "byteOffset": len(buf), "byteLength": len(data)}
                     | ({"target": target} if target else {}))
        buf.extend(data)
        buf.extend(b"\0" * (-len(buf) % 4))
        return len(views) - 1

    def vec3(values: list[float], **extra) -> int:
        accessors.append({"bufferView": add(struct.pack(f"<{len(values)}f", *values)),
                          "componentType": 5126, "count": len(values) // 3, "type": "VEC3", **extra})
        return len(accessors) - 1

    pos = vec3(positions, min=[0, 0, 0], max=[1, 1, 0])
    accessors.append({"bufferView": add(struct.pack("<6H", *indices)), "componentType": 5123,
                      "count": 6, "type": "SCALAR"})
    idx = len(accessors) - 1
    targets = [{"POSITION": vec3(jaw)}]
    if len(names) > 1:
        if sparse:
            sparse_indices = add(struct.pack("<2H", 2, 3))
            sparse_values = add(struct.pack("<6f", 0, 0, 0.1, 0, 0, 0.1))
            accessors.append({"componentType": 5126, "count": 4, "type": "VEC3",
                              "sparse": {"count": 2,
                                         "indices": {"bufferView": sparse_indices, "componentType": 5123},
                                         "values": {"bufferView": sparse_values}}})
            targets.append({"POSITION": len(accessors) - 1})
        else:
            targets.append({"POSITION": vec3([0.05] * 12)})
    document = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "translation": [0, 1.5, 0]}],
        "meshes": [{"name": "face",
                    "primitives": [{"attributes": {"POSITION": pos}, "indices": idx, "targets": targets}],
                    "weights": [0.0] * len(targets),
                    "extras": {"targetNames": names}}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": 0}],
    }
    if with_animation:
        times = add(struct.pack("<3f", 0, 0.5, 1))
        accessors.append({"bufferView": times, "componentType": 5126, "count": 3, "type": "SCALAR",
                          "min": [0], "max": [1]})
        t = len(accessors) - 1
        weights = add(struct.pack(f"<{3 * len(targets)}f", *([0.0, 0.5, 1.0] * len(targets))))
        accessors.append({"bufferView": weights, "componentType": 5126, "count": 3 * len(targets),
                          "type": "SCALAR"})
        w = len(accessors) - 1
        document["animations"] = [{"name": "talk", "samplers": [{"input": t, "output": w}],
                                   "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}]
    document["buffers"][0]["byteLength"] = len(buf)
    return document, bytes(buf)


def gltf_seeds(out: Path) -> None:
    cases = {
        "arkit_two_targets.glb": (False, ["jawOpen", "mouthClose"], False),
        "sparse_target.glb": (True, ["jawOpen", "mouthClose"], False),
        "animated.glb": (False, ["jawOpen", "mouthClose"], True),
        "no_arkit_names.glb": (False, ["Frown", "Smile"], False),
        "duplicate_names.glb": (False, ["jawOpen", "jawOpen"], False),
    }
    for name, (sparse, names, animated) in cases.items():
        document, buf = head_document(sparse, names, animated)
        write(out / name, glb(document, buf))
    # The same head as .gltf text with its buffer in a data URI.
    document, buf = head_document(True, ["jawOpen", "mouthClose"], True)
    document["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(buf).decode()
    write(out / "data_uri.gltf", json.dumps(document, indent=1).encode())
    # No mesh at all.
    write(out / "empty_scene.gltf", json.dumps({"asset": {"version": "2.0"}, "scenes": [{}]}).encode())


def text_seeds() -> None:
    obj = {
        "triangle.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        "quad_groups.obj": "o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
                           "g top\nf 1/1/1 2/1/1 3/1/1 4/1/1\n",
        "negative_indices.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nmtllib missing.mtl\nusemtl skin\n",
        "no_faces.obj": "v 0 0 0\nv 1 0 0\n",
    }
    for name, text in obj.items():
        write(SEEDS / "obj_import" / name, text.encode())
    tsv = {
        "bob.tsv": "# bob\n0.00\t0.10\tsil\n0.10\t0.18\tB\n0.18 0.30 AA1\n0.30\t0.38\tB\n0.38\t0.60\t\n",
        "overlap.tsv": "0\t0.2\tM\n0.199\t0.4\tAH0\n0.4\t0.5\tsp\n",
        "long.tsv": "0\t3600\tsil\n",
        "bad_line.tsv": "0\t0.1\n",
    }
    for name, text in tsv.items():
        write(SEEDS / "phone_tsv" / name, text.encode())
    motions = {
        "two_channels.json": {"fps": 30.0, "names": ["jawOpen", "mouthClose"],
                              "frames": [[0.0, 0.0], [0.5, 0.1], [0.2, 0.9]]},
        "empty.json": {"fps": 60.0, "names": [], "frames": []},
        "odd_fps.json": {"fps": 0.001, "names": ["eyeBlinkLeft"], "frames": [[1.0]]},
    }
    for name, motion in motions.items():
        write(SEEDS / "motion_json" / name, json.dumps(motion).encode())


def pack(config: Path, weights: Path, template: Path | None, kind: int) -> bytes:
    c, w = config.read_bytes(), weights.read_bytes()
    t = template.read_bytes() if template else b""
    return bytes([kind]) + struct.pack("<I", len(c)) + c + struct.pack("<I", len(w)) + w + t


def model_seeds(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    fixtures = ROOT / "tests" / "fixtures"
    for name in ["tiny_whisper_two_stage", "tiny_causal_no_codebook", "tiny_wav2vec_two_stage"]:
        d = fixtures / "model" / name
        write(out / f"{name}.bin", pack(d / "model.json", d / "model.safetensors", None, 0))
    for name in ["faceformer_biwi", "codetalker_biwi"]:
        d = fixtures / "peers" / name
        write(out / f"{name}.bin",
              pack(d / "config.json", d / "model.safetensors", d / "template.safetensors", 1))


def main() -> None:
    if sys.argv[1:] == ["seeds"]:
        for target in ["audio_decode", "resample_stream", "gltf_import", "obj_import", "phone_tsv",
                       "motion_json"]:
            shutil.rmtree(SEEDS / target, ignore_errors=True)
        audio_seeds(SEEDS / "audio_decode")
        resample_seeds(SEEDS / "resample_stream")
        gltf_seeds(SEEDS / "gltf_import")
        text_seeds()
    elif len(sys.argv) == 3 and sys.argv[1] == "models":
        model_seeds(Path(sys.argv[2]))
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
