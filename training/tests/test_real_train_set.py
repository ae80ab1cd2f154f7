"""Real speech for training (training/real_speech/train_set.py), the narrowed selection split of
validate_real and the fine-tune start of train_stage2, on small synthetic inputs written here."""

import json
import shutil
import stat
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from training.corpus.arpabet import Segment, from_tsv, to_tsv
from training.corpus.audio import write_wav
from training.real_speech import train_set as ts
from training.real_speech.sources import ASTERISK, RECORDINGS, validation_members

from facetalk_train import validate_real as vr
from facetalk_train.train_stage2 import init_from

ALLISON = ts.TRAIN_SOURCES[0]


def test_prompt_texts_and_spoken_words():
    doc = b"; a comment\n\nactivated: Activated.\nbeep: [this is a simple beep tone]\n" \
          b"dictate/forhelp: press 0 for help\nvm-star: press * or #\n"
    texts = ts.prompt_texts(doc)
    assert texts == {"activated": "Activated.", "beep": "[this is a simple beep tone]",
                     "dictate/forhelp": "press 0 for help", "vm-star": "press * or #"}
    assert ts.spoken_text(texts["activated"]) == "activated"
    assert ts.spoken_text(texts["beep"]) is None
    assert ts.spoken_text(texts["dictate/forhelp"]) == "press zero for help"
    assert ts.spoken_text(texts["vm-star"]) == "press star or pound"
    assert ts.spoken_text("") is None
    assert ts.spoken_text("Goodbye (said twice)") is None


def test_validation_prompts_are_never_training_prompts():
    held = [r for r in RECORDINGS if r.archive == ALLISON.audio_archive]
    assert len(held) == 7
    keys = [Path(r.audio).stem for r in held] + ["activated", "letters/b", "beep"]
    texts = {k: "Some words." for k in keys}
    texts["beep"] = "[a beep]"
    members = {f"{ASTERISK}/{k}.wav" for k in keys if k != "letters/b"} | {f"{ASTERISK}/letters/b.wav"}
    recs = ts.select_prompts(ALLISON, texts, members, validation_members())
    assert [r.name for r in recs] == ["real-allison_activated", "real-allison_letters-b"]
    assert all(r.audio.startswith(ASTERISK + "/") for r in recs)
    assert recs[0].transcript(None) == "some words"
    # without the exclusion the seven validation prompts would be taken
    assert len(ts.select_prompts(ALLISON, texts, members, set())) == 9


def test_plan_is_seeded_with_clean_first_copies_and_training_styles():
    manifest = [{"name": f"real-allison_{k}", "voice": "real-allison"} for k in ("a", "b", "c")]
    a, b = ts.plan(manifest, 3, seed=5), ts.plan(manifest, 3, seed=5)
    assert a == b and len(a) == 9
    assert ts.plan(manifest, 3, seed=6) != a
    assert len({it["id"] for it in a}) == 9
    assert all(it["augmentation"] == [] for it in a if it["copy"] == 0)
    assert all(it["style"] in ts.TRAIN_STYLES and it["style"] != "lazy" for it in a)
    assert all(it["id"].startswith(f"real-allison__{it['style']}_") for it in a)


FAKE_ANIMATOR = """\
#!{python}
import json, sys
args = sys.argv[1:]
tsv = args[args.index("--phones") + 1]
out = args[args.index("-o") + 1]
end = max(float(l.split("\\t")[1]) for l in open(tsv) if l.strip() and not l.startswith("#"))
names = ["n%02d" % i for i in range(52)]
frames = [[(k % 7) / 10.0] * 52 for k in range(int(end * 30) + 2)]
json.dump({{"fps": 30, "names": names, "frames": frames}}, open(out, "w"))
"""


@pytest.fixture
def labelled(tmp_path):
    out = tmp_path / "real"
    lab = out / "labelled"
    (lab / "audio").mkdir(parents=True)
    (lab / "phones").mkdir()
    t = np.arange(16000) / 16000
    write_wav(lab / "audio" / "real-allison_map.wav", (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32))
    segs = [Segment(0.0, 0.2, "sil"), Segment(0.2, 0.4, "M"), Segment(0.4, 0.7, "AE"),
            Segment(0.7, 0.8, "P"), Segment(0.8, 1.0, "sil")]
    (lab / "phones" / "real-allison_map.tsv").write_text(to_tsv(segs, "map"))
    (lab / "manifest.json").write_text(json.dumps([{
        "name": "real-allison_map", "voice": "real-allison", "source": ALLISON.speaker, "licence": ALLISON.licence,
        "transcript": "map", "alignment": "automatic", "duration_s": 1.0, "audio": "audio/real-allison_map.wav",
        "phones": "phones/real-allison_map.tsv", "package": "asterisk-core-sounds-en-wav 1.6.1-1 (debian)",
        "member": f"{ASTERISK}/map.wav"}]))
    fake = tmp_path / "facetalk"
    fake.write_text(FAKE_ANIMATOR.format(python=sys.executable))
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    return out, fake


@pytest.mark.skipif(shutil.which("sox") is None, reason="sox is needed for the augmentation")
def test_build_writes_corpus_items_with_animator_motion(labelled, monkeypatch):
    out, fake = labelled
    # a tempo step on every augmented copy, so the timings must be rescaled with the audio
    monkeypatch.setattr(ts.augment, "draw", lambda rng: [{"type": "tempo", "factor": 1.25},
                                                         {"type": "gain", "db": -6.0}])
    rows = ts.build(out, copies=2, seed=3, facetalk_bin=str(fake), log=lambda *a: None)
    assert len(rows) == 2
    clean, fast = sorted(rows, key=lambda r: r["synthesis"]["copy"])
    assert clean["augmentation"] == [] and clean["duration_s"] == pytest.approx(1.0)
    assert fast["duration_s"] == pytest.approx(0.8, abs=1e-3)
    assert fast["phones"][-1][1] == pytest.approx(0.8, abs=1e-3)  # the timings follow the tempo
    for r in rows:
        assert r["split"] == "train" and r["voice_kind"] == "human"
        m = np.load(out / "motion" / f"{r['id']}.npy")
        assert m.shape == (r["frames"], 52) and m.dtype == np.float32
        assert (out / "wav" / f"{r['id']}.wav").exists()
        assert from_tsv((out / "phones" / f"{r['id']}.tsv").read_text())[1].phone == "M"
    manifest = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert sorted(r["id"] for r in manifest) == sorted(r["id"] for r in rows)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["sources"][0]["licence"].startswith("CC-BY-SA-3.0")
    assert len(meta["sources"][0]["audio_sha256"]) == 64


def _mini_corpus(root: Path, rows: list[dict]) -> None:
    for sub in ("wav", "motion", "phones", "cache/whisper-abc"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    for r in rows:
        write_wav(root / "wav" / f"{r['id']}.wav", np.zeros(1600, np.float32))
        np.save(root / "motion" / f"{r['id']}.npy", np.zeros((4, 52), np.float32))
        (root / "phones" / f"{r['id']}.tsv").write_text("0\t0.1\tsil\n")
        np.save(root / "cache" / "whisper-abc" / f"{r['id']}-0.npy", np.ones((5, 384), np.float32))
    (root / "manifest.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (root / "meta.json").write_text(json.dumps({"fps": 30, "names": None}))
    np.save(root / "templates.npy", np.zeros((3, 3), np.float32))


def test_mix_links_both_corpora_and_oversamples_real(tmp_path):
    syn, real, out = tmp_path / "syn", tmp_path / "real", tmp_path / "mixed"
    _mini_corpus(syn, [{"id": "v__neutral_0001", "split": "train", "style": "neutral"},
                       {"id": "v__neutral_0002", "split": "val", "style": "neutral"},
                       {"id": "v__lazy_0001", "split": "test_voices", "style": "lazy"}])
    _mini_corpus(real, [{"id": "real-allison__stern_0001", "split": "train", "style": "stern"}])
    before = sorted(p.name for p in syn.rglob("*"))
    sizes = ts.mix(real, syn, out, repeat=3, log=lambda *a: None)
    assert sizes == {"train": 4, "val": 1, "test": 0, "test_voices": 1}
    train = (out / "splits" / "train.txt").read_text().split()
    assert train == ["v__neutral_0001"] + ["real-allison__stern_0001"] * 3
    assert (out / "splits" / "val.txt").read_text().split() == ["v__neutral_0002"]
    for uid in ("v__neutral_0001", "real-allison__stern_0001"):
        assert (out / "wav" / f"{uid}.wav").is_symlink() and (out / "motion" / f"{uid}.npy").exists()
    assert (out / "cache" / "whisper-abc" / "v__neutral_0001-0.npy").is_symlink()
    assert not (out / "cache" / "whisper-abc").is_symlink()  # new features land in the mix's own cache
    assert sorted(p.name for p in syn.rglob("*")) == before  # the synthetic corpus is untouched
    assert json.loads((out / "meta.json").read_text())["mixed"]["repeat"] == 3
    with pytest.raises(ValueError):
        ts.mix(real, syn, syn)
    with pytest.raises(ValueError):
        ts.mix(syn, syn, tmp_path / "clash")


def test_mixed_corpus_reads_as_one_training_set(tmp_path):
    from facetalk_train.data import Corpus, DataConfig
    syn, real, out = tmp_path / "syn", tmp_path / "real", tmp_path / "mixed"
    _mini_corpus(syn, [{"id": "v__neutral_0001", "split": "train", "style": "neutral"}])
    _mini_corpus(real, [{"id": "real-allison__stern_0001", "split": "train", "style": "stern"}])
    ts.mix(real, syn, out, repeat=2, log=lambda *a: None)
    c = Corpus(DataConfig(root=str(out)))
    assert [u.id for u in c.split("train")] == ["v__neutral_0001"] + ["real-allison__stern_0001"] * 2
    assert c.load_motion("real-allison__stern_0001").shape == (4, 52)


def test_narrowed_selection_split_never_moves_recordings_into_test():
    allison = {"source": "Asterisk (Allison Smith)"}
    ps = {"source": "pocketsphinx tests"}
    other = {"source": "LibriSpeech"}
    assert [vr.split_of(e) for e in (allison, ps, other)] == ["selection", "selection", "test"]
    narrow = ("pocketsphinx tests",)
    assert [vr.split_of(e, narrow) for e in (allison, ps, other)] == ["excluded", "selection", "test"]
    with pytest.raises(ValueError):
        vr.check_selection_sources(["LibriSpeech"])  # a test source can never select
    with pytest.raises(ValueError):
        vr.check_selection_sources([])


def test_init_from_loads_weights_and_checks_styles(tmp_path):
    src, dst = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    path = tmp_path / "ckpt.pt"
    torch.save({"model": src.state_dict(), "styles": ["a", "b"]}, path)
    init_from(dst, path, ["a", "b"])
    assert torch.equal(dst.weight, src.weight) and torch.equal(dst.bias, src.bias)
    with pytest.raises(ValueError):
        init_from(torch.nn.Linear(3, 2), path, ["b", "a"])


def test_frame_weights_weight_the_sealed_and_the_open_frames():
    from facetalk_train.arkit import JAW_OPEN, MOUTH_CLOSE
    from facetalk_train.data import DataConfig, collate, frame_weights
    from facetalk_train.models.stage2 import masked_mse
    motion = torch.zeros(4, 52)
    motion[1:3, MOUTH_CLOSE] = torch.tensor([1.0, 0.5])
    cfg = DataConfig(mouth_close="seal_fraction", closure_weight=4.0)
    w = frame_weights(motion, cfg)
    assert torch.allclose(w, torch.tensor([1.0, 5.0, 3.0, 1.0]))
    opened = motion.clone()
    opened[3, JAW_OPEN] = 0.25
    both = DataConfig(mouth_close="seal_fraction", closure_weight=4.0, open_weight=8.0)
    assert torch.allclose(frame_weights(opened, both), torch.tensor([1.0, 5.0, 3.0, 3.0]))
    with pytest.raises(ValueError):
        frame_weights(motion, DataConfig(mouth_close="weight", closure_weight=4.0))
    items = [{"id": "a", "style": 0, "motion": motion, "frame_weight": w},
             {"id": "b", "style": 0, "motion": motion[:2], "frame_weight": w[:2]}]
    batch = collate(items)
    assert batch["frame_weight"].shape == (2, 4) and batch["frame_weight"][1, 2:].abs().sum() == 0
    # a weighted mean: the frames of weight 5 count five times
    pred, target = torch.zeros(1, 2, 3), torch.tensor([[[1.0] * 3, [3.0] * 3]])
    assert masked_mse(pred, target, torch.tensor([[1.0, 5.0]])) == pytest.approx((1 + 5 * 9) / 6)
    assert masked_mse(pred, target, torch.tensor([[True, True]])) == pytest.approx(5.0)
