"""The official side of the peer benchmark (``cargo bench -p facetalk --bench peers``).

The official FaceFormer and CodeTalker code is not part of this repository: it is imported from
checkouts of ``EvelynFan/FaceFormer`` and ``Doubiiu/CodeTalker`` under ``--official DIR``
(``DIR/FaceFormer``, ``DIR/CodeTalker``), unmodified. The one patch is the one the peer fixtures
use: ``Wav2Vec2Model.from_pretrained`` builds the model from the ``facebook/wav2vec2-base-960h``
configuration (``convert_peer.WAV2VEC2_BASE``) instead of downloading it. Run with a Python
whose ``transformers`` is the version both repositories pin (4.6.1, ``pip install --no-deps``;
see docs/peers.md).

    python training/bench_peers.py prepare --official DIR --work WORK [--seed 1]
        builds both models at the official VOCASET sizes (FaceFormer d=64; CodeTalker 1024
        hidden, 6+6 stage-1 layers, 6 stage-2 layers, 16 codes of 64 per frame, 256 codes;
        wav2vec2-base; 5023 vertices) with seeded random weights, saves them as their training
        code does (``model.pth``; ``stage1.pth.tar``/``stage2.pth.tar``), and converts them with
        ``convert_peer.py`` into WORK/faceformer and WORK/codetalker.
    python training/bench_peers.py predict --official DIR --work WORK --model faceformer|codetalker
        --audio WAV --threads N [--save PRED.npy]
        loads the saved checkpoint as the official demo does, runs ``predict`` on the 16 kHz WAV
        (normalised as ``Wav2Vec2Processor`` does) with ``torch.set_num_threads(N)``, and prints
        ``{"seconds": …, "frames": …, "peak_kib": …}`` (peak resident memory, model included).

The random weights are PyTorch's default initialisation, except the tensors both models
initialise to zero (FaceFormer's ``vertice_map_r``, CodeTalker's ``feat_map``), which are drawn
so that the motion, the fed-back frames and the chosen codes vary.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
import types
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import convert_peer  # noqa: E402
from facetalk_train.data import VOCASET_TRAIN, read_wav  # noqa: E402

VERTICES = 5023
SUBJECTS = " ".join(VOCASET_TRAIN)
# FaceFormer's VOCASET arguments (its README: feature_dim 64, period 30, 5023*3 vertices).
FACEFORMER_ARGS = {
    "dataset": "vocaset",
    "feature_dim": 64,
    "vertice_dim": 3 * VERTICES,
    "period": 30,
    "train_subjects": SUBJECTS,
}
# CodeTalker's config/vocaset/demo.yaml, NETWORK + VQuantizer + PREDICTOR.
CODETALKER_ARGS = {
    "dataset": "vocaset",
    "train_subjects": SUBJECTS,
    "arch": "stage2",
    "in_dim": 3 * VERTICES,
    "hidden_size": 1024,
    "num_hidden_layers": 6,
    "num_attention_heads": 8,
    "intermediate_size": 1536,
    "window_size": 1,
    "quant_factor": 0,
    "face_quan_num": 16,
    "neg": 0.2,
    "autoencoder": "stage1_vocaset",
    "INaffine": False,
    "style_emb_method": "nnemb",
    "n_embed": 256,
    "zquant_dim": 64,
    "feature_dim": 1024,
    "vertice_dim": 3 * VERTICES,
    "device": "cpu",
    "period": 30,
    "wav2vec2model_path": "facebook/wav2vec2-base-960h",
    "teacher_forcing": True,
    "num_layers": 6,
    "n_head": 4,
}


def import_official(official: Path) -> types.SimpleNamespace:
    """The official modules, with ``from_pretrained`` building wav2vec2 from its config."""
    import transformers

    for repo in ("CodeTalker", "FaceFormer"):
        src = official / repo
        if not src.is_dir():
            raise SystemExit(f"{src}: no checkout of the official {repo} repository here")
        sys.path.insert(0, str(src))
    import faceformer  # FaceFormer/faceformer.py
    import models  # CodeTalker/models/__init__.py
    import models.lib.wav2vec as ct_wav2vec
    import wav2vec as ff_wav2vec  # FaceFormer/wav2vec.py
    from base.baseTrainer import load_state_dict, save_checkpoint
    from base.config import CfgNode

    def from_config(cls, name_or_path, *args, **kwargs):
        model = cls(transformers.Wav2Vec2Config(**convert_peer.WAV2VEC2_BASE))
        model.eval()  # as from_pretrained returns it
        return model

    ff_wav2vec.Wav2Vec2Model.from_pretrained = classmethod(from_config)
    ct_wav2vec.Wav2Vec2Model.from_pretrained = classmethod(from_config)
    return types.SimpleNamespace(
        faceformer=faceformer,
        get_model=models.get_model,
        save_checkpoint=save_checkpoint,
        load_state_dict=load_state_dict,
        CfgNode=CfgNode,
    )


def codetalker_cfg(official, sources: Path):
    """CodeTalker's configuration, its stage 1 read from ``sources/stage1.pth.tar``."""
    cfg = official.CfgNode(dict(CODETALKER_ARGS))
    cfg.vqvae_pretrained_path = str(sources / "stage1.pth.tar")
    return cfg


def draw(linear, gen, std: float) -> None:
    """Replace a zero-initialised linear layer's weights with N(0, std²)."""
    import torch

    with torch.no_grad():
        linear.weight.copy_(torch.randn(linear.weight.shape, generator=gen) * std)
        if linear.bias is not None:
            linear.bias.copy_(torch.randn(linear.bias.shape, generator=gen) * std)


def prepare(official_dir: Path, work: Path, seed: int) -> None:
    import torch

    official = import_official(official_dir)
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    sources = work / "official"
    sources.mkdir(parents=True, exist_ok=True)
    template = (torch.randn((VERTICES, 3), generator=gen) * 0.1).numpy().astype(np.float32)
    np.save(sources / "template.npy", template)

    # FaceFormer, saved as its main.py saves it.
    ff = official.faceformer.Faceformer(argparse.Namespace(device="cpu", **FACEFORMER_ARGS))
    draw(ff.vertice_map_r, gen, 1e-3 / math.sqrt(FACEFORMER_ARGS["feature_dim"]))
    torch.save(ff.state_dict(), sources / "faceformer.pth")
    (sources / "faceformer.json").write_text(json.dumps(FACEFORMER_ARGS, indent=1))

    # CodeTalker: stage 1, then stage 2 (whose constructor loads stage 1), as its trainer saves.
    cfg = codetalker_cfg(official, sources)
    cfg.arch = cfg.autoencoder
    stage1 = official.get_model(cfg)
    official.save_checkpoint(stage1, sav_path=str(sources), filename="stage1.pth.tar", stage=1)
    cfg.arch = "stage2"
    stage2 = official.get_model(cfg)
    draw(stage2.feat_map, gen, 1.0 / math.sqrt(cfg.feature_dim))
    official.save_checkpoint(stage2, sav_path=str(sources), filename="stage2.pth.tar", stage=2)
    (sources / "codetalker.json").write_text(json.dumps(CODETALKER_ARGS, indent=1))

    for argv in (
        ["faceformer", "--checkpoint", sources / "faceformer.pth"],
        ["codetalker", "--stage1", sources / "stage1.pth.tar",
         "--stage2", sources / "stage2.pth.tar"],
    ):
        kind = argv[0]
        argv += ["--config", sources / f"{kind}.json", "--template", sources / "template.npy",
                 "-o", work / kind]
        if convert_peer.main([str(a) for a in argv]) != 0:
            raise SystemExit(f"convert_peer.py {kind} failed")


def normalised(samples: np.ndarray) -> np.ndarray:
    """Wav2Vec2FeatureExtractor(do_normalize=True): zero mean, unit variance (eps 1e-7)."""
    return ((samples - samples.mean()) / np.sqrt(samples.var() + 1e-7)).astype(np.float32)


def predict(official_dir: Path, work: Path, model_kind: str, audio_path: Path, threads: int,
            save: Path | None) -> None:
    import torch

    torch.set_num_threads(threads)
    official = import_official(official_dir)
    sources = work / "official"
    n_subjects = len(VOCASET_TRAIN)
    if model_kind == "faceformer":  # as demo.py loads it
        model = official.faceformer.Faceformer(
            argparse.Namespace(device="cpu", **FACEFORMER_ARGS))
        model.load_state_dict(torch.load(sources / "faceformer.pth", map_location="cpu"))
    else:  # as main/demo.py loads it
        cfg = codetalker_cfg(official, sources)
        model = official.get_model(cfg)
        checkpoint = torch.load(sources / "stage2.pth.tar", map_location="cpu")
        official.load_state_dict(model, checkpoint["state_dict"], strict=False)
    model.eval()
    template = torch.FloatTensor(np.load(sources / "template.npy").reshape(1, -1))
    one_hot = torch.FloatTensor(np.eye(n_subjects)[0].reshape(1, -1))
    samples, rate = read_wav(audio_path)
    if rate != 16000:
        raise SystemExit(f"{audio_path}: {rate} Hz, expected 16 kHz")
    audio = torch.FloatTensor(normalised(samples).reshape(1, -1))
    with torch.no_grad():
        start = time.perf_counter()
        prediction = model.predict(audio, template, one_hot)
        seconds = time.perf_counter() - start
    prediction = prediction.squeeze(0).numpy().reshape(-1, VERTICES, 3)
    if save is not None:
        np.save(save, prediction)
    print(json.dumps({"seconds": seconds, "frames": int(prediction.shape[0]),
                      "peak_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                      "torch": torch.__version__, "threads": torch.get_num_threads()}))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("prepare", "predict"):
        p = sub.add_parser(name)
        p.add_argument("--official", type=Path, required=True,
                       help="the folder holding the FaceFormer and CodeTalker checkouts")
        p.add_argument("--work", type=Path, required=True, help="the benchmark's folder")
    sub.choices["prepare"].add_argument("--seed", type=int, default=1)
    p = sub.choices["predict"]
    p.add_argument("--model", choices=("faceformer", "codetalker"), required=True)
    p.add_argument("--audio", type=Path, required=True, help="16 kHz mono 16-bit WAV")
    p.add_argument("--threads", type=int, required=True)
    p.add_argument("--save", type=Path, help="write the prediction [T, V, 3] here (.npy)")
    args = parser.parse_args(argv)
    if args.command == "prepare":
        prepare(args.official, args.work, args.seed)
    else:
        predict(args.official, args.work, args.model, args.audio, args.threads, args.save)
    return 0


if __name__ == "__main__":
    sys.exit(main())
