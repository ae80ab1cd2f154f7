"""Streaming distillation of the Whisper front end: the banded encoder learns to match the full one.

    python -m facetalk_train.distill_whisper --out training/data/whisper/tiny_en_stream.safetensors \\
        [--corpus training/data/corpus] [--steps 900] [--lr 2e-4]

Whisper was trained to attend a whole 30 s window; the streaming front end (``whisper.py``) lets each
layer see only ``left_context`` past and ``lookahead_frames`` future frames, which moves its hidden
states far from the ones Whisper's training shaped (on held-out real speech at the phases training
uses, cosine 0.35 to the whole-window states; the rest of the model then learns from features that
carry less of what Whisper heard). The
student here is that banded encoder, started from tiny.en; the teacher is the same weights attending
the whole window, frozen. The loss is the mean squared error between their final hidden states
(after ``ln_post``) on 30 s windows of speech; the student's positions start at a random phase, as
in training. Only the transformer blocks and ``ln_post`` learn: the convolutions, the positional
table and the mel filters stay Whisper's. No labels are used.

Speech: real recordings of speakers none of the validation sets holds — the Asterisk prompt sets
of other languages (``UNLABELLED_SOURCES``, Debian archives pinned by sha256; bilabials are made
the same way in all of them) — plus, with ``--corpus``, the training split of the synthetic corpus.
Clips are packed in order into 30 s windows; the last windows of each real source are kept out to
report the distance on audio the student was not trained on.

Quiet (``with_quiet``): recorded prompts are nearly all speech, but a stream starts and pauses in
silence, and the causal normalisation makes quiet stretches at a stream's start look loud. So a
share of the windows begins with, or has in its middle, a stretch of digital silence or of low
noise (white or brown, −90…−45 dBFS), and some windows are quiet throughout; the teacher's states
on them are the targets as everywhere else. The held-out distance is reported on speech as it is
and on the same windows made quiet the same way.

Writes the student in the tensor names of ``convert`` (loadable by ``WhisperConfig.weights``) and
``OUT.json`` beside it (sources, steps, the held-out distance before and after).
"""

from __future__ import annotations

import argparse
import json
import random
import subprocess
import tarfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from training.real_speech.fetch import SourceMissing, download, open_archive
from training.real_speech.sources import ARCHIVES, validation_members

from .data import QUIET_DBFS, load_audio, quiet
from .whisper import SAMPLE_RATE, WhisperConfig, WhisperEncoder, log_mel, read_weights

WINDOW_SECONDS = 30.0
DEFAULT_DOWNLOADS = Path(__file__).resolve().parents[1] / "data" / "real_speech" / "downloads"


@dataclass(frozen=True)
class UnlabelledSource:
    """A folder of recordings of one speaker in a pinned archive (``real_speech.sources.ARCHIVES``)."""

    name: str
    archive: str
    folder: str
    speaker: str
    licence: str


UNLABELLED_SOURCES = (
    UnlabelledSource("june-fr", "asterisk_fr_wav", "usr/share/asterisk/sounds/fr_CA_f_June",
                     "June Wallack (Canadian French, female)", "CC-BY-SA-3.0"),
    UnlabelledSource("carlo-it", "asterisk_it_wav", "usr/share/asterisk/sounds/it_IT_m_Carlo",
                     "Carlo (Italian, male)", "CC-BY-SA-3.0"),
    UnlabelledSource("menardi-it", "asterisk_it_menardi_wav", "usr/share/asterisk/sounds/it_IT_f_Menardi",
                     "Paola Dal Zot (Italian, female; Marco Menardi's prompts)", "CC-BY-SA-3.0"),
    UnlabelledSource("ivrvoice-ru", "asterisk_ru_wav", "usr/share/asterisk/sounds/ru_RU_f_IvrvoiceRU",
                     "IVR Voice RU (Russian, female)", "CC-BY-SA-3.0"),
)
# Not Allison Smith's prompt sets (the English, Spanish and Italian core sounds): her English
# prompts are in the real-speech selection split, whose speakers no part of the model may train on.
HELD_OUT_WINDOWS = 3  # the last windows of each real source: the distance on audio not trained on
QUIET_LEAD_P = 0.4  # share of windows that start with a quiet stretch …
QUIET_LEAD_S = (0.5, 8.0)  # … of this many seconds
QUIET_GAP_P = 0.3  # share of windows with a quiet stretch replacing speech in their middle …
QUIET_GAP_S = (0.5, 4.0)
QUIET_ONLY_SHARE = 0.05  # windows added that are quiet throughout (a share of the speech windows)


def decode(data: bytes, suffix: str) -> np.ndarray:
    """16 kHz mono float32 samples of an audio file's bytes (sox, no dither)."""
    done = subprocess.run(["sox", "-D", "-R", "-t", suffix.lstrip("."), "-", "-t", "raw", "-r", str(SAMPLE_RATE),
                           "-c", "1", "-b", "16", "-e", "signed", "-"], input=data, capture_output=True)
    if done.returncode != 0:
        raise ValueError(f"sox could not decode a {suffix} file: {done.stderr.decode(errors='replace').strip()}")
    return np.frombuffer(done.stdout, np.int16).astype(np.float32) / 32768.0


def source_clips(source: UnlabelledSource, downloads: Path) -> list[np.ndarray]:
    """The source's recordings, its archive downloaded (and its hash checked) on first use."""
    tar = open_archive(download(ARCHIVES[source.archive], downloads))
    return archive_clips(tar, source, validation_members())


def archive_clips(tar: tarfile.TarFile, source: UnlabelledSource, excluded: set[tuple[str, str]]) -> list[np.ndarray]:
    """The ``.wav`` members under the source's folder, sorted by name, except ``excluded``
    (``(archive, member)``), as 16 kHz samples."""
    members = {(m.name[2:] if m.name.startswith("./") else m.name): m for m in tar.getmembers() if m.isfile()}
    clips = []
    for name in sorted(members):
        if not (name.startswith(source.folder + "/") and name.endswith(".wav")) or (source.archive, name) in excluded:
            continue
        clips.append(decode(tar.extractfile(members[name]).read(), ".wav"))
    return clips


def corpus_clips(root: Path, limit_seconds: float, seed: int = 1) -> list[np.ndarray]:
    """Audio of the synthetic corpus's training split, utterances in an order drawn from ``seed``
    (so every voice is in it), up to ``limit_seconds``."""
    ids = [json.loads(line)["id"] for line in (root / "manifest.jsonl").read_text().splitlines()
           if line.strip() and json.loads(line)["split"] == "train"]
    random.Random(seed).shuffle(ids)
    clips, total = [], 0.0
    for uid in ids:
        if total >= limit_seconds:
            break
        clips.append(load_audio(root / "wav" / f"{uid}.wav"))
        total += len(clips[-1]) / SAMPLE_RATE
    return clips


def pack(clips: list[np.ndarray], seconds: float = WINDOW_SECONDS) -> list[np.ndarray]:
    """Clips concatenated in order and cut into windows of ``seconds`` (the last one dropped if
    shorter than a third of a window)."""
    n = int(seconds * SAMPLE_RATE)
    audio = np.concatenate(clips) if clips else np.zeros(0, np.float32)
    windows = [audio[i:i + n] for i in range(0, len(audio), n)]
    return [w for w in windows if len(w) >= n // 3]


def with_quiet(windows: list[np.ndarray], seed: int) -> list[np.ndarray]:
    """``windows`` with quiet stretches put in (see the module's doc), then the windows that are
    quiet throughout appended; deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    out = []
    for w in windows:
        w = w.copy()
        if rng.random() < QUIET_LEAD_P:
            k = min(len(w), int(rng.uniform(*QUIET_LEAD_S) * SAMPLE_RATE))
            w[:k] = quiet(k, rng)
        if rng.random() < QUIET_GAP_P:
            k = min(len(w) // 2, int(rng.uniform(*QUIET_GAP_S) * SAMPLE_RATE))
            at = int(rng.integers(0, len(w) - k + 1))
            w[at:at + k] = quiet(k, rng)
        out.append(w)
    n = int(WINDOW_SECONDS * SAMPLE_RATE)
    out += [quiet(n, rng) for _ in range(max(1, round(QUIET_ONLY_SHARE * len(windows))))]
    return out


def load_encoders(state: dict, cfg: WhisperConfig) -> tuple[WhisperEncoder, WhisperEncoder]:
    """(teacher: the whole window, frozen; student: the band of ``cfg``, its blocks and
    ``ln_post`` trainable), both from the tensors ``state``."""
    teacher = WhisperEncoder.load(WhisperConfig(**{**cfg.to_dict(), "left_context": None,
                                                   "lookahead_frames": None}), state)
    student = WhisperEncoder.load(cfg, state)
    student.train()
    for name, p in student.named_parameters():
        p.requires_grad_(name.startswith(("blocks.", "ln_post.")))
    return teacher, student


def mels(windows: list[np.ndarray], filters: torch.Tensor) -> list[torch.Tensor]:
    """The causal log-mel ``[M, 80]`` of each window (what the streaming front end computes)."""
    return [log_mel(w, filters, "causal") for w in windows]


@torch.no_grad()
def targets(teacher: WhisperEncoder, mel: list[torch.Tensor]) -> list[torch.Tensor]:
    """The teacher's hidden states of each window, positions from 0 (as Whisper was trained)."""
    return [teacher(m[None])[0].to(torch.float16) for m in mel]


@torch.no_grad()
def distance(student: WhisperEncoder, mel: list[torch.Tensor], target: list[torch.Tensor]) -> dict:
    """Mean squared error to the teacher relative to the teacher's variance, and mean cosine."""
    was = student.training
    student.eval()
    err = var = cos = n = 0.0
    for i, (m, t) in enumerate(zip(mel, target)):
        y, t = student(m[None], phase=(i * 397) % student.cfg.n_ctx)[0], t.to(torch.float32)
        err += float(((y - t) ** 2).sum())
        var += float(((t - t.mean(0)) ** 2).sum())
        cos += float(torch.nn.functional.cosine_similarity(y, t, dim=1).sum())
        n += t.shape[0]
    student.train(was)
    return {"relative_mse": err / var, "cosine": cos / n}


def distill(student: WhisperEncoder, mel: list[torch.Tensor], target: list[torch.Tensor], steps: int,
            lr: float, seed: int, log=print, held_out=None) -> list[dict]:
    """``steps`` AdamW steps of one window each (cosine schedule, 5 % warm-up); returns the log."""
    rng = random.Random(seed)
    params = [p for p in student.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=0.0)
    warm = max(1, steps // 20)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: min(1.0, (k + 1) / warm) * 0.5 * (1 + np.cos(np.pi * min(k, steps) / steps)))
    history, order, t0 = [], [], time.time()
    for step in range(1, steps + 1):
        if not order:
            order = list(range(len(mel)))
            rng.shuffle(order)
        i = order.pop()
        y = student(mel[i][None], phase=rng.randrange(student.cfg.n_ctx))[0]
        loss = torch.nn.functional.mse_loss(y, target[i].to(torch.float32))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        sched.step()
        if step % 50 == 0 or step == steps:
            entry = {"step": step, "loss": float(loss.detach()), "seconds": round(time.time() - t0, 1)}
            if held_out is not None and (step % 200 == 0 or step == steps):
                entry["held_out"] = distance(student, *held_out)
            history.append(entry)
            log(json.dumps(entry))
    return history


def save_student(student: WhisperEncoder, out: Path, info: dict) -> None:
    """The student's tensors (float16 values stored as float32, the names of ``convert``) and
    ``OUT.json``; each file written whole through a temporary name."""
    from safetensors.torch import save_file  # noqa: PLC0415

    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part")
    # rounded to float16, the precision an export stores the encoder in: training then reads the
    # features the runtime computes
    save_file({k: v.detach().to(torch.float16).to(torch.float32).contiguous() for k, v in student.state_dict().items()},
              str(part),
              metadata={"source": "openai/whisper tiny.en (MIT), distilled for streaming by facetalk_train.distill_whisper"})
    part.replace(out)
    meta = out.with_suffix(".json")
    meta_part = meta.with_name(meta.name + ".part")
    meta_part.write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    meta_part.replace(meta)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m facetalk_train.distill_whisper", description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", default="training/data/whisper/tiny_en.safetensors", help="the teacher (from convert)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--corpus", type=Path, default=None, help="also the synthetic corpus's training audio")
    ap.add_argument("--corpus-minutes", type=float, default=60.0)
    ap.add_argument("--downloads", type=Path, default=DEFAULT_DOWNLOADS)
    ap.add_argument("--held-out-windows", type=int, default=HELD_OUT_WINDOWS,
                    help="windows at the end of each real source kept out (the reported distance)")
    ap.add_argument("--steps", type=int, default=900)
    ap.add_argument("--lr", type=float, default=2e-4)
    ap.add_argument("--left-context", type=int, default=100)
    ap.add_argument("--lookahead-frames", type=int, default=1)
    ap.add_argument("--no-quiet", action="store_true", help="speech only: no quiet stretches or windows")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    cfg = WhisperConfig(left_context=args.left_context, lookahead_frames=args.lookahead_frames, weights=args.weights)
    try:
        teacher, student = load_encoders(read_weights(args.weights), cfg)
        real = [(source, pack(source_clips(source, args.downloads))) for source in UNLABELLED_SOURCES]
        corpus = None if args.corpus is None else pack(corpus_clips(args.corpus, 60.0 * args.corpus_minutes, args.seed))
    except (OSError, ValueError, KeyError, RuntimeError, SourceMissing) as e:
        raise SystemExit(f"distill_whisper: {e}") from e
    train_windows, held_windows, sources = [], [], []
    for source, windows in real:
        cut = max(0, len(windows) - args.held_out_windows)
        train_windows.extend(windows[:cut])
        held_windows.extend(windows[cut:])
        sources.append({"name": source.name, "speaker": source.speaker, "licence": source.licence,
                        "archive": ARCHIVES[source.archive].filename, "sha256": ARCHIVES[source.archive].sha256,
                        "windows": len(windows), "held_out_windows": len(windows) - cut})
        print(f"{source.name}: {len(windows)} windows of {WINDOW_SECONDS:g} s", flush=True)
    if corpus is not None:
        train_windows.extend(corpus)
        sources.append({"name": "synthetic corpus (train split)", "root": str(args.corpus), "windows": len(corpus)})
        print(f"corpus: {len(corpus)} windows", flush=True)
    if not args.no_quiet:
        train_windows = with_quiet(train_windows, args.seed)
    quiet_windows = with_quiet(held_windows, args.seed + 1)
    train_mel, held_mel = mels(train_windows, student.mel_filters), mels(held_windows, student.mel_filters)
    quiet_mel = mels(quiet_windows, student.mel_filters)
    train_target = targets(teacher, train_mel)
    held_target, quiet_target = targets(teacher, held_mel), targets(teacher, quiet_mel)
    before = {"speech": distance(student, held_mel, held_target), "quiet": distance(student, quiet_mel, quiet_target)}
    print(json.dumps({"held_out_before": before}), flush=True)
    history = distill(student, train_mel, train_target, args.steps, args.lr, args.seed,
                      held_out=(held_mel, held_target))
    after = {"speech": distance(student, held_mel, held_target), "quiet": distance(student, quiet_mel, quiet_target)}
    info = {"teacher": args.weights, "band": {"left_context": args.left_context, "lookahead_frames": args.lookahead_frames},
            "steps": args.steps, "lr": args.lr, "seed": args.seed, "window_seconds": WINDOW_SECONDS,
            "quiet": None if args.no_quiet else {
                "lead_p": QUIET_LEAD_P, "lead_s": QUIET_LEAD_S, "gap_p": QUIET_GAP_P, "gap_s": QUIET_GAP_S,
                "quiet_only_share": QUIET_ONLY_SHARE, "dbfs": QUIET_DBFS, "windows": len(train_windows)},
            "sources": sources, "held_out": {"before": before, "after": after}, "history": history}
    save_student(student.eval(), args.out, info)
    print(json.dumps({"held_out_after": after, "out": str(args.out)}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
