"""Generate the corpus: N hours from a seed, in parallel, then print its statistics.

    python -m training.corpus.build --hours 3 --seed 1 --out training/out/corpus [--jobs 2]
        [--facetalk-bin PATH] [--vertices float32|float16|none] [--voices a,b] [--no-motion]

Each utterance: a voice and style (the speaker), a sentence, prosody drawn from the voice's
ranges -> the engine's audio and phone timings -> 16 kHz -> augmentation (tempo, pitch: timing-
changing "content" steps first; then reverb, band, noise, gain) -> the animator on the timings
(and the content-augmented, channel-clean audio for loudness and pitch) -> ARKit weights ->
default-head vertices. The plan (every random draw) comes from the seed alone; Piper's own noise
is not seeded, so its audio varies between runs, but its timings always come with it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import os
import random
import shutil
import sys
import time
import traceback
from dataclasses import asdict
from pathlib import Path

import numpy as np

from . import augment, checks, engines, stats
from .animate import AnimatorMissing, animate, find_binary
from .arpabet import to_json, write_tsv
from .audio import RATE, write_wav
from .engines import Job
from .layout import dirs, utt_id, write_manifest, write_splits
from .sentences import Sentence, load as load_sentences
from .voices import (BY_NAME, HELD_OUT_SHARE_SCALE, HELD_OUT_STYLES, HELD_OUT_VOICES, MOST_NATURAL,
                     STYLES, VOICES, speaker)

FPS = 30
CONTENT_STEPS = ("tempo", "pitch")
PIPER_HELD_OUT_STYLE_SHARE = 0.03  # of the hours: the most natural voice, unseen style, test sentences
SECONDS_PER_CHAR = 0.052  # planning estimate of speech length (fitted on a built corpus)


def sentence_split(sid: str) -> str:
    """train / val / test by sentence, fixed for every seed (a hash of the sentence id)."""
    h = int(hashlib.md5(sid.encode()).hexdigest(), 16) % 20
    return "test" if h < 2 else "val" if h < 4 else "train"


def estimate_seconds(text: str, stretch: float) -> float:
    return 0.4 + SECONDS_PER_CHAR * len(text) * stretch


def plan(hours: float, seed: int, voices: list[str] | None = None,
         sentences: list[Sentence] | None = None) -> list[dict]:
    """Every utterance to make, with all its random choices, from the seed."""
    rng = random.Random(seed)
    sents = sentences or load_sentences()
    by_split: dict[str, list[Sentence]] = {"train": [], "val": [], "test": []}
    for s in sents:
        by_split[sentence_split(s.id)].append(s)
    vs = [BY_NAME[v] for v in voices] if voices else list(VOICES)
    total = hours * 3600
    def share(v) -> float:
        return v.share * (HELD_OUT_SHARE_SCALE if v.name in HELD_OUT_VOICES else 1.0)

    shares = sum(share(v) for v in vs)
    budgets = []  # (voice, style pool, sentence pool, split, seconds)
    train_styles = [s for s in STYLES if s not in HELD_OUT_STYLES]
    for v in vs:
        sec = total * share(v) / shares
        if v.name in HELD_OUT_VOICES:
            budgets.append((v, list(STYLES), by_split["test"], "test_voices", sec))
        elif v.name == MOST_NATURAL and HELD_OUT_STYLES:
            held = min(sec, total * PIPER_HELD_OUT_STYLE_SHARE)
            budgets.append((v, list(HELD_OUT_STYLES), by_split["test"], "test_voices", held))
            budgets.append((v, train_styles, sents, None, sec - held))
        else:
            budgets.append((v, train_styles, sents, None, sec))
    items, seqs = [], {}
    # one shuffled order per sentence pool, consumed by the voices in turn (wrapping round), so
    # together they cover as many distinct sentences as the hours allow
    orders: dict[int, list[Sentence]] = {}
    cursor: dict[int, int] = {}
    for v, styles, pool, split, sec in budgets:
        if id(pool) not in orders:
            orders[id(pool)] = rng.sample(pool, len(pool))
            cursor[id(pool)] = 0
        order = orders[id(pool)]
        acc, n = 0.0, 0
        while order:
            s = order[cursor[id(pool)] % len(order)]
            style = rng.choice(styles)
            job = v.job(s.text, rng, key="")
            aug = augment.draw(rng)
            tempo = next((a["factor"] for a in aug if a["type"] == "tempo"), 1.0)
            est = estimate_seconds(s.text, job.stretch) / tempo
            if n and acc + est / 2 > sec:  # stop where the total is nearest the budget
                break
            cursor[id(pool)] += 1
            acc += est
            n += 1
            spk = speaker(v.name, style)
            seqs[spk] = seqs.get(spk, 0) + 1
            uid = utt_id(spk, seqs[spk])
            job.key = uid
            items.append({"id": uid, "speaker": spk, "voice": v.name, "engine": v.engine,
                          "engine_voice": v.voice, "voice_kind": v.natural, "style": style,
                          "sentence_id": s.id, "source": s.source, "text": s.text,
                          "split": split or sentence_split(s.id), "job": asdict(job),
                          "augmentation": aug, "seed": rng.randrange(1 << 31)})
    return items


def batches(items: list[dict], size: int = 8) -> list[list[dict]]:
    """Groups of one voice (festival runs one process per batch), interleaved across voices so
    both workers get a mix of engines."""
    per_voice: dict[str, list[dict]] = {}
    for it in items:
        per_voice.setdefault(it["voice"], []).append(it)
    groups = [[v[i:i + size] for i in range(0, len(v), size)] for v in per_voice.values()]
    out = []
    while any(groups):
        for g in groups:
            if g:
                out.append(g.pop(0))
    return out


def probe_voices(voices: list[tuple[str, str, str]], workdir: Path) -> None:
    """Synthesises one short sentence with each planned ``(voice, engine, engine_voice)``, so that
    a voice its engine lacks (a festival voice package not installed) stops the build before any
    work instead of leaving a corpus without that voice's hours."""
    workdir.mkdir(parents=True, exist_ok=True)
    failed = []
    try:
        for name, engine, engine_voice in voices:
            job = engines.Job(text="Hello there.", voice=engine_voice, key=f"probe_{name}")
            try:
                engines.get(engine).synthesize([job], workdir)
            except Exception as e:  # noqa: BLE001 - every failure is reported below, by voice
                failed.append(f"{name} ({engine} voice {engine_voice!r}): {str(e).strip()[-300:]}")
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    if failed:
        raise engines.EngineMissing(
            "voices that cannot synthesise (install the packages in training/requirements.txt, "
            "or leave them out with --voices):\n  " + "\n  ".join(failed))


# --------------------------------------------------------------------------------------------
# Worker
# --------------------------------------------------------------------------------------------

_CFG: dict = {}


def _init(cfg: dict) -> None:
    _CFG.update(cfg)
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def make_batch(batch: list[dict]) -> list[dict]:
    """Synthesise, augment, animate and store one batch; the manifest rows (or errors)."""
    cfg = _CFG
    out = Path(cfg["out"])
    d = dirs(out)
    tmp = out / ".tmp" / f"w{os.getpid()}"
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        eng = engines.get(batch[0]["engine"])
        results = eng.synthesize([Job(**{**it["job"], "seed": it["seed"]}) for it in batch], tmp)
    except Exception as e:  # noqa: BLE001 - reported per item
        return [{"id": it["id"], "error": f"synthesis: {e}"} for it in batch]
    head = None
    if not cfg["no_motion"]:  # vertices are always derived for the lip check, stored on request
        from .head import load as load_head
        head = load_head(Path(cfg["glb"]))
        regions = checks.load_regions(Path(cfg["regions"]))
    rows = []
    for it, res in zip(batch, results):
        try:
            rows.append(make_one(it, res, d, tmp, head, regions if head else None, cfg))
        except Exception as e:  # noqa: BLE001
            rows.append({"id": it["id"], "error": f"{e}\n{traceback.format_exc()[-1500:]}"})
    return rows


def make_one(it: dict, res, d: dict, tmp: Path, head, regions, cfg: dict) -> dict:
    uid = it["id"]
    # timing agreement, measured on the clean synthesis
    errs = checks.onset_errors(res.audio, RATE, res.segments)
    onsets = {"n": len(errs), "errors_ms": [round(e["err"] * 1000, 1) for e in errs if e["err"] is not None]}
    content = [s for s in it["augmentation"] if s["type"] in CONTENT_STEPS]
    channel = [s for s in it["augmentation"] if s["type"] not in CONTENT_STEPS]
    x, segs = augment.apply(res.audio, res.segments, content, tmp, uid)
    clean_wav = tmp / f"{uid}_clean.wav"
    write_wav(clean_wav, x)
    y, _ = augment.apply(x, segs, channel, tmp, uid)
    write_wav(d["wav"] / f"{uid}.wav", y)
    write_tsv(d["phones"] / f"{uid}.tsv", segs, f"{uid}: {it['text']}")
    dur = len(y) / RATE
    row = {k: it[k] for k in ("id", "speaker", "voice", "engine", "engine_voice", "voice_kind",
                              "style", "sentence_id", "source", "text", "split", "augmentation", "seed")}
    job = it["job"]
    row.update({"duration_s": round(dur, 4), "fps": FPS, "phones": to_json(segs), "n_phones":
                sum(s.phone != "sil" for s in segs), "onsets": onsets,
                "synthesis": {"stretch": round(job["stretch"], 4), "semitones": round(job["semitones"], 3),
                              "pitch_range": round(job["pitch_range"], 3),
                              **{k: round(v, 4) for k, v in job["extra"].items()}}})
    if not cfg["no_motion"]:
        motion, _ = animate(segs, tmp, uid, binary=Path(cfg["bin"]), fps=FPS, style=it["style"],
                            seed=it["seed"], audio=clean_wav, names=cfg.get("names"))
        np.save(d["motion"] / f"{uid}.npy", motion.astype(np.float32))
        row["frames"] = int(len(motion))
        c = checks.check_weights(motion)
        row["checks"] = {"weights_ok": c["ok"], "weights_min": round(c["min"], 4), "weights_max": round(c["max"], 4)}
        if head is not None:
            verts = head.vertices(motion)
            b = checks.check_bilabials([(segs, verts)], regions, FPS)
            row["checks"].update({"bilabials": b["bilabials"], "bilabials_missed": b["missed"],
                                  "vertices_finite": bool(np.isfinite(verts).all()),
                                  "min_lip_opening_mm": b["min_opening_any_frame_mm"]})
            if cfg["vertices"] != "none":
                np.save(d["vertices_npy"] / f"{uid}.npy", verts.astype(cfg["vertices"]))
    else:
        row["frames"] = int(np.ceil(dur * FPS))
    clean_wav.unlink(missing_ok=True)
    return row


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------


def _display_path(p: Path) -> str:
    from .head import REPO
    try:
        return str(Path(p).resolve().relative_to(REPO))
    except ValueError:
        return str(p)


def build(out: Path, hours: float, seed: int, jobs: int = 2, facetalk_bin: str | None = None,
          vertices: str = "float32", voices: list[str] | None = None, no_motion: bool = False,
          glb: Path | None = None, regions: Path | None = None, log=print) -> dict:
    from .head import DEFAULT_GLB, DEFAULT_REGIONS
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    binary = None
    if not no_motion:
        binary = find_binary(facetalk_bin)  # fails early, with how to build it
    items = plan(hours, seed, voices)
    missing = sorted({it["engine"] for it in items if not engines.available(it["engine"])})
    if missing:
        raise engines.EngineMissing(f"engines not installed: {', '.join(missing)}")
    probe_voices(sorted({(it["voice"], it["engine"], it["engine_voice"]) for it in items}), out / ".probe")
    names = None
    if not no_motion:
        from .head import load as load_head
        h = load_head(glb or DEFAULT_GLB)
        names = h.names
        np.save(out / "templates.npy", h.template())
        # The evaluation head (training/facetalk_train/evaluate.py): the rig and its regions.
        np.savez(out / "rig.npz", neutral=h.template(),
                 deltas=h.deltas.reshape(len(names), -1, 3).astype(np.float32), names=np.array(names))
        shutil.copyfile(regions or DEFAULT_REGIONS, out / "regions.json")
    cfg = {"out": str(out), "bin": str(binary) if binary else None, "vertices": vertices,
           "no_motion": no_motion, "glb": str(glb or DEFAULT_GLB),
           "regions": str(regions or DEFAULT_REGIONS), "names": names}
    t0 = time.time()
    rows, errors = [], []
    bs = batches(items)
    log(f"planned {len(items)} utterances (~{hours:.3f} h) in {len(bs)} batches on {jobs} processes")
    if jobs <= 1:
        _init(cfg)
        results = map(make_batch, bs)
        pool = None
    else:
        pool = mp.get_context("fork").Pool(jobs, initializer=_init, initargs=(cfg,))
        results = pool.imap_unordered(make_batch, bs)
    done_s = 0.0
    for k, res in enumerate(results):
        for r in res:
            (errors if "error" in r else rows).append(r)
            done_s += r.get("duration_s", 0.0)
        if (k + 1) % max(1, len(bs) // 20) == 0:
            el = time.time() - t0
            log(f"  {k + 1}/{len(bs)} batches, {done_s / 60:.1f} min of speech in {el:.0f} s "
                f"({done_s / max(el, 1e-9):.2f}x real time)")
    if pool:
        pool.close()
        pool.join()
    shutil.rmtree(out / ".tmp", ignore_errors=True)
    elapsed = time.time() - t0
    write_manifest(out, rows)
    write_splits(out, rows)
    meta = {"fps": FPS, "names": names, "n_vertices": None if names is None else int(np.load(out / "templates.npy").shape[0]),
            "vertices_dtype": vertices, "seed": seed, "hours_requested": hours,
            "voices": [asdict(v) for v in VOICES if not voices or v.name in voices],
            "styles": list(STYLES), "held_out_voices": list(HELD_OUT_VOICES),
            "held_out_styles": list(HELD_OUT_STYLES), "most_natural_voice": MOST_NATURAL,
            "animator": _display_path(binary) if binary else None, "build_seconds": round(elapsed, 1),
            "jobs": jobs, "errors": len(errors)}
    (out / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    s = stats.compute(rows)
    s["build_seconds"] = round(elapsed, 1)
    s["real_time_factor"] = round(s["hours"] * 3600 / max(elapsed, 1e-9), 3)
    (out / "stats.json").write_text(json.dumps(s, indent=1) + "\n")
    if errors:
        (out / "errors.jsonl").write_text("".join(json.dumps(e) + "\n" for e in errors))
    log(stats.format_stats(s))
    log(f"built in {elapsed:.1f} s ({s['real_time_factor']:.2f}x real time, {jobs} processes); "
        f"{len(errors)} errors")
    return s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Generate the facetalk talking-face corpus.")
    ap.add_argument("--out", type=Path, default=Path("training/out/corpus"))
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--hours", type=float)
    g.add_argument("--minutes", type=float)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--facetalk-bin", default=None, help="path of the facetalk binary")
    ap.add_argument("--vertices", choices=["float32", "float16", "none"], default="float32")
    ap.add_argument("--voices", default=None, help="comma-separated voice names (default: all)")
    ap.add_argument("--no-motion", action="store_true", help="audio and timings only (no animator)")
    a = ap.parse_args(argv)
    hours = a.hours if a.hours is not None else (a.minutes / 60 if a.minutes is not None else 3.0)
    try:
        s = build(a.out, hours, a.seed, a.jobs, a.facetalk_bin, a.vertices,
                  a.voices.split(",") if a.voices else None, a.no_motion)
    except (AnimatorMissing, engines.EngineMissing) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0 if s["utterances"] else 1


if __name__ == "__main__":
    sys.exit(main())
