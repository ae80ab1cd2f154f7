"""Real recorded speech for TRAINING stage 2 (issue 14), labelled automatically.

    python -m training.real_speech.train_set label --out training/data/real_train
    python -m training.real_speech.train_set build --out training/data/real_train [--copies 4]
    python -m training.real_speech.train_set mix --real training/data/real_train \\
        --synthetic training/data/corpus --out training/data/corpus_real [--repeat 1]

``label``: every prompt of the training sources (``TRAIN_SOURCES``: archives pinned by sha256 in
``sources.ARCHIVES``, licences recorded here and in the manifest) whose text is speech is converted
to 16 kHz (sox, no dither), force-aligned with pocketsphinx (``align``) and written in the layout
of ``training.real_speech.fetch`` (``OUT/labelled/{audio,phones,alignments}``,
``OUT/labelled/manifest.json``). Prompts of the validation set (``sources.RECORDINGS``) are never
labelled: they stay out of training.

``build``: each labelled recording becomes ``--copies`` corpus utterances (copy 0 clean, the rest
with a chain of the corpus's augmentation, ``training.corpus.augment``: tempo and pitch change the
audio the animator hears and rescale the timings; reverb, band, noise and gain only the stored
audio), each with a training style drawn from the seed, animated by the phone animator
(``facetalk animate --phones``, the corpus's teacher, with the recording's loudness and pitch) on
the aligned phones. Written in the corpus layout (``training.corpus.layout``) into ``OUT``:
``wav/``, ``motion/``, ``phones/``, ``manifest.jsonl`` (split ``train``), ``meta.json``.

``mix``: a corpus folder of symbolic links that the trainer reads as one corpus: the synthetic
corpus's files (its Whisper feature cache included, so nothing is recomputed) plus the real
utterances; ``splits/train.txt`` lists the synthetic training utterances and every real one
``--repeat`` times (oversampling), ``splits/{val,test,test_voices}.txt`` are the synthetic
corpus's. The synthetic corpus is not modified.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import random
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from training.corpus import augment
from training.corpus.animate import animate, find_binary
from training.corpus.arpabet import from_tsv, to_json, write_tsv
from training.corpus.audio import RATE, read_wav, write_wav
from training.corpus.layout import SPLITS, utt_id, write_manifest
from training.corpus.voices import HELD_OUT_STYLES, STYLES

from . import align
from .fetch import Members, download, open_archive, prepare, write_text
from .sources import ARCHIVES, ASTERISK, Recording, validation_members

REPO = Path(__file__).resolve().parents[2]
DEFAULT_OUT = REPO / "training" / "data" / "real_train"
FPS = 30
CONTENT_STEPS = ("tempo", "pitch")
TRAIN_STYLES = tuple(s for s in STYLES if s not in HELD_OUT_STYLES)
PROMPTS_MEMBER = "usr/share/doc/asterisk-core-sounds-en/core-sounds-en.txt.gz"


@dataclass(frozen=True)
class TrainSource:
    """A set of prompts read by one speaker: the audio archive, the text archive and member."""
    name: str  # corpus voice id
    speaker: str
    licence: str
    audio_archive: str
    audio_dir: str
    text_archive: str
    text_member: str


TRAIN_SOURCES = (
    TrainSource("real-allison", "Allison Smith (Asterisk core sounds, US English, female)",
                "CC-BY-SA-3.0 (Asterisk core sounds, Allison Smith; Digium)", "asterisk_wav", ASTERISK,
                "asterisk_text", PROMPTS_MEMBER),
)

# What the prompts' symbols are spoken as (Asterisk's IVR texts: "press * to ...", "#").
SPOKEN = {"*": " star ", "#": " pound ", "&": " and ", "%": " percent ", "@": " at "}


# Words of the training prompts missing from pocketsphinx's dictionary (CMUdict phones; the
# prompt list's typos "umute", "represenatives", "indentified", "witheld" as spoken).
TRAIN_WORDS = {
    "unmute": "AH N M Y UW T", "umute": "AH N M Y UW T", "unmuted": "AH N M Y UW T IH D",
    "digium": "D IH JH IY AH M", "forevermore": "F ER EH V ER M AO R", "undelete": "AH N D IH L IY T",
    "undeleted": "AH N D IH L IY T IH D", "rerecord": "R IY R IH K AO R D", "ivr": "AY V IY AA R",
    "www": "D AH B AH L Y UW D AH B AH L Y UW D AH B AH L Y UW", "fourtieth": "F AO R T IY AH TH",
    "touchtone": "T AH CH T OW N", "semicolon": "S EH M IY K OW L AH N", "caret": "K EH R AH T",
    "backtick": "B AE K T IH K", "lowercase": "L OW ER K EY S", "uppercase": "AH P ER K EY S",
    "xray": "EH K S R EY", "represenatives": "R EH P R AH Z EH N T AH T IH V Z", "dahdi": "D AA D IY",
    "mgcp": "EH M JH IY S IY P IY", "indentified": "AY D EH N T AH F AY D", "witheld": "W IH TH HH EH L D",
    "prepend": "P R IY P EH N D", "prepending": "P R IY P EH N D IH NG",
}


def prompt_texts(doc: bytes) -> dict[str, str]:
    """``key: text`` lines of an Asterisk prompt list (``;`` comments, blank lines skipped)."""
    out = {}
    for line in doc.decode("utf-8").splitlines():
        if not line.strip() or line.lstrip().startswith(";") or ":" not in line:
            continue
        key, text = line.split(":", 1)
        if key.strip() and " " not in key.strip():
            out[key.strip()] = " ".join(text.split())
    return out


def spoken_text(text: str) -> str | None:
    """The words the speaker says, or None for a non-speech prompt (``[beep tone]``), an empty one
    or one with a bracketed or parenthesised aside (what is said there is not known)."""
    if not text or re.search(r"[\[\]()<>]", text):
        return None
    for sym, word in SPOKEN.items():
        text = text.replace(sym, word)
    said = " ".join(align.words(text))
    return said or None


def recordings(source: TrainSource, read: Members) -> list[Recording]:
    """The source's prompts that are speech, have audio and are not validation recordings."""
    texts = prompt_texts(gzip.decompress(read(source.text_archive, source.text_member)))
    return select_prompts(source, texts, set(audio_members(read, source)), validation_members())


def select_prompts(source: TrainSource, texts: dict[str, str], members: set[str],
                   excluded: set[tuple[str, str]]) -> list[Recording]:
    """``Recording``s of the prompts in ``texts`` that are speech (``spoken_text``), whose audio
    member exists and is not in ``excluded`` (``(archive, member)``), sorted by key."""
    out = []
    for key, text in sorted(texts.items()):
        member = f"{source.audio_dir}/{key}.wav"
        said = spoken_text(text)
        if said is None or member not in members or (source.audio_archive, member) in excluded:
            continue
        name = f"{source.name}_{key.replace('/', '-')}"
        out.append(Recording(name, source.speaker, source.licence, source.audio_archive, member,
                             lambda read, said=said: said))
    return out


def audio_members(read: Members, source: TrainSource) -> list[str]:
    """The ``.wav`` members under the source's audio folder."""
    tar = open_archive(download(ARCHIVES[source.audio_archive], read.downloads))
    names = [n[2:] if n.startswith("./") else n for n in tar.getnames()]
    return [n for n in names if n.startswith(source.audio_dir + "/") and n.endswith(".wav")]


def label(out: Path, downloads: Path | None = None, log=print) -> list[dict]:
    """Aligns every training prompt; writes ``out/labelled`` and returns its manifest."""
    if not align.available():
        raise SystemExit("pocketsphinx is needed: pip install -r training/real_speech/requirements.txt")
    for word, phones in TRAIN_WORDS.items():  # added for these prompts only (the validation
        align.EXTRA_WORDS.setdefault(word, phones)  # transcripts use none of them)
    dest = out / "labelled"
    for sub in ("audio", "phones", "alignments"):
        (dest / sub).mkdir(parents=True, exist_ok=True)
    read = Members(downloads or out / "downloads")
    manifest, failed = [], []
    for source in TRAIN_SOURCES:
        recs = recordings(source, read)
        log(f"{source.name}: {len(recs)} prompts to align")
        for k, rec in enumerate(recs):
            try:
                entry = prepare(rec, read, dest)
            except (ValueError, KeyError, align.AlignmentFailed) as e:
                failed.append({"name": rec.name, "error": str(e)[:300]})
                for stale in (dest / "audio" / f"{rec.name}.wav", dest / "phones" / f"{rec.name}.tsv",
                              dest / "alignments" / f"{rec.name}.json"):
                    stale.unlink(missing_ok=True)
                continue
            entry["voice"] = source.name
            manifest.append(entry)
            if (k + 1) % 50 == 0:
                log(f"  {k + 1}/{len(recs)}")
    write_text(dest / "manifest.json", json.dumps(manifest, indent=1, ensure_ascii=False) + "\n")
    write_text(dest / "failed.json", json.dumps(failed, indent=1) + "\n")
    total = sum(e["duration_s"] for e in manifest)
    log(f"labelled {len(manifest)} recordings ({total / 60:.1f} min), {len(failed)} not aligned")
    return manifest


def plan(manifest: list[dict], copies: int, seed: int) -> list[dict]:
    """Every utterance to make: ``(recording, copy, style, augmentation, seed)``, from the seed."""
    rng = random.Random(seed)
    items, seqs = [], {}
    for entry in sorted(manifest, key=lambda e: e["name"]):
        for copy in range(copies):
            style = rng.choice(TRAIN_STYLES)
            aug = [] if copy == 0 else augment.draw(rng)
            spk = f"{entry.get('voice', 'real')}__{style}"
            seqs[spk] = seqs.get(spk, 0) + 1
            items.append({"id": utt_id(spk, seqs[spk]), "speaker": spk, "voice": entry.get("voice", "real"),
                          "style": style, "recording": entry["name"], "copy": copy, "augmentation": aug,
                          "seed": rng.randrange(1 << 31)})
    return items


def build(out: Path, copies: int = 4, seed: int = 1, facetalk_bin: str | None = None,
          names: list[str] | None = None, log=print) -> list[dict]:
    """The corpus utterances of the labelled recordings (see the module doc); returns the rows."""
    labelled = out / "labelled"
    manifest = {e["name"]: e for e in json.loads((labelled / "manifest.json").read_text())}
    binary = find_binary(facetalk_bin)
    for sub in ("wav", "motion", "phones"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    rows = []
    items = plan(list(manifest.values()), copies, seed)
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        tmp = Path(tmp)
        for k, it in enumerate(items):
            entry = manifest[it["recording"]]
            rows.append(make_one(it, entry, labelled, out, tmp, binary, names))
            if (k + 1) % 100 == 0:
                log(f"  {k + 1}/{len(items)} utterances")
    write_manifest(out, rows)
    meta = {"fps": FPS, "names": names, "copies": copies, "seed": seed,
            "sources": [{"voice": s.name, "speaker": s.speaker, "licence": s.licence,
                         "audio": f"{ARCHIVES[s.audio_archive].package} {ARCHIVES[s.audio_archive].version}",
                         "audio_sha256": ARCHIVES[s.audio_archive].sha256,
                         "text": f"{ARCHIVES[s.text_archive].package} {ARCHIVES[s.text_archive].version}",
                         "text_sha256": ARCHIVES[s.text_archive].sha256} for s in TRAIN_SOURCES],
            "labels": "pocketsphinx forced alignment of the prompt text; motion by the phone animator",
            "animator": str(binary), "hours": round(sum(r["duration_s"] for r in rows) / 3600, 4)}
    (out / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    log(f"{len(rows)} utterances, {meta['hours']:.2f} h, in {out}")
    return rows


def make_one(it: dict, entry: dict, labelled: Path, out: Path, tmp: Path, binary: Path,
             names: list[str] | None) -> dict:
    """One utterance: augmentation, the animator on the (rescaled) phones, the files, its row."""
    uid = it["id"]
    x, rate = read_wav(labelled / entry["audio"])
    if rate != RATE:
        raise ValueError(f"{entry['audio']}: {rate} Hz, expected {RATE}")
    segs = from_tsv((labelled / entry["phones"]).read_text())
    content = [s for s in it["augmentation"] if s["type"] in CONTENT_STEPS]
    channel = [s for s in it["augmentation"] if s["type"] not in CONTENT_STEPS]
    x, segs = augment.apply(x, segs, content, tmp, uid)
    clean_wav = tmp / f"{uid}_clean.wav"
    write_wav(clean_wav, x)
    y, _ = augment.apply(x, segs, channel, tmp, uid)
    write_wav(out / "wav" / f"{uid}.wav", y)
    write_tsv(out / "phones" / f"{uid}.tsv", segs, f"{uid}: {entry['transcript']}")
    motion, _ = animate(segs, tmp, uid, binary=binary, fps=FPS, style=it["style"], seed=it["seed"],
                        audio=clean_wav, names=names)
    np.save(out / "motion" / f"{uid}.npy", motion.astype(np.float32))
    clean_wav.unlink(missing_ok=True)
    return {"id": uid, "speaker": it["speaker"], "voice": it["voice"], "engine": "recorded",
            "engine_voice": entry["source"], "voice_kind": "human", "style": it["style"],
            "sentence_id": entry["name"], "source": entry["licence"], "text": entry["transcript"],
            "split": "train", "duration_s": round(len(y) / RATE, 4), "frames": int(len(motion)), "fps": FPS,
            "synthesis": {"recording": entry["name"], "member": entry["member"], "package": entry["package"],
                          "alignment": entry["alignment"], "copy": it["copy"]},
            "augmentation": it["augmentation"], "phones": to_json(segs),
            "n_phones": sum(s.phone != "sil" for s in segs), "seed": it["seed"]}


def _link(src: Path, dst: Path) -> None:
    if dst.is_symlink() or dst.exists():
        dst.unlink()
    os.symlink(os.path.abspath(src), dst)


def mix(real: Path, synthetic: Path, out: Path, repeat: int = 1, log=print) -> dict[str, int]:
    """The mixed corpus of links (see the module doc); returns the split sizes."""
    real, synthetic, out = Path(real), Path(synthetic), Path(out)
    if out.resolve() == synthetic.resolve():
        raise ValueError("mix writes a new folder, never into the synthetic corpus")
    if repeat < 1:
        raise ValueError("repeat must be at least 1")
    out.mkdir(parents=True, exist_ok=True)
    syn_rows = [json.loads(line) for line in (synthetic / "manifest.jsonl").read_text().splitlines() if line.strip()]
    real_rows = [json.loads(line) for line in (real / "manifest.jsonl").read_text().splitlines() if line.strip()]
    clash = {r["id"] for r in syn_rows} & {r["id"] for r in real_rows}
    if clash:
        raise ValueError(f"ids in both corpora: {sorted(clash)[:5]}")
    for sub in ("wav", "motion", "phones"):
        (out / sub).mkdir(exist_ok=True)
        for root, rows in ((synthetic, syn_rows), (real, real_rows)):
            ext = "tsv" if sub == "phones" else "wav" if sub == "wav" else "npy"
            for r in rows:
                src = root / sub / f"{r['id']}.{ext}"
                if src.exists():
                    _link(src, out / sub / src.name)
    for name in ("templates.npy", "rig.npz", "regions.json", "stats.json"):
        if (synthetic / name).exists():
            _link(synthetic / name, out / name)
    # The Whisper features of the synthetic utterances: linked file by file, so that the new
    # utterances' features are written into this corpus's own cache folder.
    cache = synthetic / "cache"
    if cache.is_dir():
        for d in cache.iterdir():
            if d.is_dir():
                (out / "cache" / d.name).mkdir(parents=True, exist_ok=True)
                for f in d.iterdir():
                    if f.suffix == ".npy":
                        _link(f, out / "cache" / d.name / f.name)
    write_manifest(out, syn_rows + real_rows)
    splits = {s: sorted(r["id"] for r in syn_rows if r.get("split") == s) for s in SPLITS}
    real_train = sorted(r["id"] for r in real_rows if r.get("split") == "train")
    splits["train"] = splits["train"] + [uid for _ in range(repeat) for uid in real_train]
    (out / "splits").mkdir(exist_ok=True)
    for s, ids in splits.items():
        (out / "splits" / f"{s}.txt").write_text("".join(f"{i}\n" for i in ids))
    meta = json.loads((synthetic / "meta.json").read_text())
    meta["mixed"] = {"synthetic": str(synthetic), "real": str(real), "repeat": repeat,
                     "real_utterances": len(real_train), "synthetic_train": len(splits["train"]) - repeat * len(real_train),
                     "real_sources": json.loads((real / "meta.json").read_text()).get("sources")
                     if (real / "meta.json").exists() else None}
    (out / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    sizes = {s: len(ids) for s, ids in splits.items()}
    log(f"mixed corpus {out}: {sizes} ({len(real_train)} real utterances x {repeat})")
    return sizes


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("label", help="align the training prompts")
    a.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a.add_argument("--downloads", type=Path, default=None,
                   help="the archives' cache (default OUT/downloads; the validation set's downloads/ may be given)")
    b = sub.add_parser("build", help="augment and animate the labelled recordings")
    b.add_argument("--out", type=Path, default=DEFAULT_OUT)
    b.add_argument("--copies", type=int, default=4)
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--facetalk-bin", default=None)
    b.add_argument("--names-from", type=Path, default=REPO / "training/data/corpus/meta.json",
                   help="a corpus meta.json whose blendshape order the motion files take")
    m = sub.add_parser("mix", help="synthetic + real corpus of links")
    m.add_argument("--real", type=Path, default=DEFAULT_OUT)
    m.add_argument("--synthetic", type=Path, default=REPO / "training/data/corpus")
    m.add_argument("--out", type=Path, required=True)
    m.add_argument("--repeat", type=int, default=1)
    args = p.parse_args(argv)
    if args.cmd == "label":
        label(args.out, args.downloads)
    elif args.cmd == "build":
        names = json.loads(args.names_from.read_text()).get("names") if args.names_from.exists() else None
        build(args.out, args.copies, args.seed, args.facetalk_bin, names)
    else:
        mix(args.real, args.synthetic, args.out, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
