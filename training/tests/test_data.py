import json
import pickle

import numpy as np
import torch

from facetalk_train.arkit import ARKIT_NAMES
from facetalk_train.data import Corpus, DataConfig, MotionDataset, collate, crop_alignment, read_wav, resample, write_wav
from facetalk_train.models.speech_encoder import FrameGather


def test_facetalk_layout_splits_from_files_and_manifest(corpus_dir, tmp_path):
    c = Corpus(DataConfig(root=str(corpus_dir)))
    assert {s: len(c.split(s)) for s in ("train", "val", "test", "test_voices")} == {
        "train": 12, "val": 2, "test": 2, "test_voices": 8}
    assert c.styles == ["style0", "style1"]
    # without split files the manifest's "split" field gives the same sets
    c2 = Corpus(DataConfig(root=str(corpus_dir), splits_dir="no-such-dir"))
    assert [u.id for u in c2.split("test_voices")] == [u.id for u in c.split("test_voices")]
    m = c.load_motion(c.split("train")[0].id)
    assert m.dtype == np.float32 and m.shape[1] == 52


def test_blendshape_columns_are_mapped_by_name(corpus_dir, tmp_path):
    root = tmp_path / "shuffled"
    (root / "motion").mkdir(parents=True)
    (root / "wav").mkdir()
    c = Corpus(DataConfig(root=str(corpus_dir)))
    uid = c.utterances[0].id
    ref = c.load_motion(uid)
    perm = np.random.default_rng(0).permutation(52)
    np.save(root / "motion" / f"{uid}.npy", ref[:, perm])
    (root / "names.json").write_text(json.dumps([ARKIT_NAMES[i][0].upper() + ARKIT_NAMES[i][1:] for i in perm]))
    (root / "wav" / f"{uid}.wav").write_bytes(c.wav_path(uid).read_bytes())
    c3 = Corpus(DataConfig(root=str(root), blendshape_names_file="names.json", manifest="none"))
    assert np.array_equal(c3.load_motion(uid), ref)


def test_vocaset_layout(vocaset_dir):
    cfg = DataConfig(root=str(vocaset_dir), layout="vocaset", motion_space="vertices")
    c = Corpus(cfg)
    assert cfg.source_fps == 60 and cfg.style_key == "speaker"
    train, test = c.split("train"), c.split("test")
    assert len(train) == 2 and len(test) == 2 and len(c.split("val")) == 2
    assert all(u.speaker == "FaceTalk_170809_00138_TA" for u in test)
    assert c.styles == ["FaceTalk_170728_03272_TA"]
    u = train[0]
    raw = np.load(c.vertices_path(u.id))
    with open(vocaset_dir / "templates.pkl", "rb") as f:
        templates = pickle.load(f)
    m = c.load_motion(u.id)
    assert m.shape == ((raw.shape[0] + 1) // 2, raw.shape[1])  # 60 → 30 fps
    assert np.allclose(m, raw[::2] - templates[u.speaker].reshape(1, -1), atol=1e-7)
    audio = c.load_audio(u.id)
    x, rate = read_wav(c.wav_path(u.id))
    assert rate == 22050 and abs(len(audio) - len(x) * 16000 / 22050) < 1
    ds = MotionDataset(c, "train")
    item = ds[0]
    assert item["mel"].shape[1] == 80 and item["motion"].shape[1] == raw.shape[1]


def test_vertex_motion_is_read_per_item_from_mapped_float16_files(vocaset_dir, tmp_path):
    import shutil

    root = tmp_path / "f16"
    shutil.copytree(vocaset_dir, root)
    for path in (root / "vertices_npy").glob("*.npy"):
        np.save(path, np.load(path).astype(np.float16))
    cfg = DataConfig(root=str(root), layout="vocaset", motion_space="vertices", crop_frames=9)
    c = Corpus(cfg)
    u = c.split("train")[0]
    raw = np.load(c.vertices_path(u.id))
    assert raw.dtype == np.float16
    full = c.load_motion(u.id)
    expected = raw.astype(np.float32)[::2] - c.template(u.speaker).reshape(1, -1)
    assert full.dtype == np.float32 and np.array_equal(full, expected)
    assert c.motion_frames(u.id) == full.shape[0] == (raw.shape[0] + 1) // 2
    assert np.array_equal(c.load_motion(u.id, frames=slice(3, 7)), full[3:7])

    # Training crops and whole validation items read their frames from the mapped file and
    # equal what the in-memory path gives; the cache keeps no motion.
    for train in (True, False):
        mapped = MotionDataset(c, "train", train=train, seed=3)
        cached = MotionDataset(c, "train", train=train, seed=3)
        cached.mapped_motion = False
        assert mapped.mapped_motion
        for i in range(len(mapped)):
            a, b = mapped[i], cached[i]
            assert a.keys() == b.keys()
            assert torch.equal(a["motion"], b["motion"]) and torch.equal(a["mel"], b["mel"])
            assert a["mel_offset"] == b["mel_offset"]
            if train:
                assert a["motion"].shape[0] == min(9, c.motion_frames(a["id"]))
        assert not any("motion" in item for item in mapped._cache.values())
        collate([mapped[i] for i in range(len(mapped))])


def test_wav_roundtrip_and_resampler(tmp_path):
    t = np.arange(22050) / 22050
    x = 0.5 * np.sin(2 * np.pi * 440 * t)
    write_wav(tmp_path / "a.wav", x, 22050)
    y, rate = read_wav(tmp_path / "a.wav")
    assert rate == 22050 and np.abs(y - x).max() < 1e-4
    z = resample(y, 22050, 16000)
    ref = 0.5 * np.sin(2 * np.pi * 440 * np.arange(len(z)) / 16000)
    assert np.abs(z - ref)[200:-200].max() < 5e-3


def test_crop_keeps_the_alignment(corpus_dir):
    c = Corpus(DataConfig(root=str(corpus_dir), crop_frames=21))
    ds = MotionDataset(c, "train", train=True)
    full = ds.load(0)
    start = 3 * crop_alignment(30)
    crop = ds.crop(full, start, 21)
    g = FrameGather(8, 2, 30)
    whole = g(full["mel"][None], start + 21)[0, start:]
    part = g(crop["mel"][None], 21, offset=crop["mel_offset"])[0]
    assert torch.equal(whole, part)
    assert torch.equal(crop["motion"], full["motion"][start : start + 21])


def test_collate_pads_and_training_crops_are_deterministic(corpus_dir):
    c = Corpus(DataConfig(root=str(corpus_dir), crop_frames=30))
    a, b = MotionDataset(c, "train", train=True, seed=5), MotionDataset(c, "train", train=True, seed=5)
    assert torch.equal(a[1]["motion"], b[1]["motion"])
    batch = collate([a[0], a[1]])
    assert batch["motion"].shape == (2, 30, 52) and batch["mel_offset"] == 24
    ev = MotionDataset(c, "val")
    batch = collate([ev[0], ev[1]])
    t0, t1 = (int(x) for x in batch["lengths"])
    assert batch["motion"].shape[1] == max(t0, t1)
    short = 0 if t0 < t1 else 1
    assert (batch["motion"][short, min(t0, t1):] == 0).all()


def test_training_batches_mix_utterances_shorter_and_longer_than_the_crop(corpus_dir):
    # Synthetic utterances are 2 s (60 frames): a crop of 45 frames cuts them, one of 90 does
    # not. Real corpora mix both in one batch; every training item must carry the same offset.
    c = Corpus(DataConfig(root=str(corpus_dir), crop_frames=45))
    long_items = MotionDataset(c, "train", train=True)
    c_short = Corpus(DataConfig(root=str(corpus_dir), crop_frames=90))
    short_items = MotionDataset(c_short, "train", train=True)
    cut, whole = long_items[0], short_items[1]
    t = short_items.load(1)["motion"].shape[0]
    assert cut["motion"].shape[0] == 45 and 45 < t < 90 and whole["motion"].shape[0] == t
    assert cut["mel_offset"] == whole["mel_offset"] > 0
    batch = collate([cut, whole])
    assert batch["motion"].shape == (2, t, 52)
    g = FrameGather(8, 2, 30)
    full = short_items.load(1)
    direct = g(full["mel"][None], t)[0]
    via_crop = g(whole["mel"][None], t, offset=whole["mel_offset"])[0]
    assert torch.equal(direct, via_crop)


def test_a_lead_in_of_quiet_is_drawn_from_the_id_and_only_before_a_rest_frame():
    from facetalk_train.data import LEAD_IN_FRAMES, lead_in

    rest = np.zeros((10, 52), np.float32)
    rest[:, ARKIT_NAMES.index("eyeBlinkLeft")] = 0.9  # the upper face does not count
    rest[:, ARKIT_NAMES.index("mouthClose")] = 1.0  # nor the seal fraction
    speaking = rest.copy()
    speaking[0, ARKIT_NAMES.index("jawOpen")] = 0.3
    drawn = [lead_in(f"u{i}", 0.5, rest, ARKIT_NAMES, 30, 16000) for i in range(200)]
    made = [d for d in drawn if d is not None]
    assert 70 <= len(made) <= 130  # about half
    for audio, frames in made:
        assert frames % 3 == 0 and LEAD_IN_FRAMES[0] <= frames <= LEAD_IN_FRAMES[1]
        assert len(audio) == frames * 16000 // 30 and np.sqrt(np.mean(audio.astype(np.float64) ** 2)) < 10 ** (-44 / 20)
    again = lead_in("u3", 0.5, rest, ARKIT_NAMES, 30, 16000)
    assert (again is None) == (drawn[3] is None) and (again is None or np.array_equal(again[0], drawn[3][0]))
    assert all(lead_in(f"u{i}", 1.0, speaking, ARKIT_NAMES, 30, 16000) is None for i in range(20))
    assert all(lead_in(f"u{i}", 0.0, rest, ARKIT_NAMES, 30, 16000) is None for i in range(20))


def test_training_items_start_with_the_lead_in_and_evaluation_items_never(corpus_dir, monkeypatch):
    from facetalk_train import data

    lead = (np.zeros(18 * 16000 // 30, np.float32), 18)
    monkeypatch.setattr(data, "lead_in", lambda *a: lead)
    plain = MotionDataset(Corpus(DataConfig(root=str(corpus_dir), crop_frames=None)), "train", train=True)
    c = Corpus(DataConfig(root=str(corpus_dir), crop_frames=None, quiet_lead_in=1.0))
    led = MotionDataset(c, "train", train=True)
    a, b = plain.load(0), led.load(0)
    assert b["motion"].shape[0] == a["motion"].shape[0] + 18
    assert torch.equal(b["motion"][18:], a["motion"]) and torch.equal(b["motion"][:18], a["motion"][:1].expand(18, -1))
    assert b["mel"].shape[0] == a["mel"].shape[0] + 60  # 0.6 s more at 100 frames a second
    assert torch.equal(MotionDataset(c, "val").load(0)["motion"], MotionDataset(plain.corpus, "val").load(0)["motion"])


def test_vertex_items_get_the_lead_in_too(corpus_dir, monkeypatch):
    """In vertex space the lead-in repeats the first stored frame, read with the crop: the whole
    item and every crop are windows of the same led-in motion."""
    from facetalk_train import data

    lead = (np.zeros(18 * 16000 // 30, np.float32), 18)
    monkeypatch.setattr(data, "lead_in", lambda *a: lead)
    cfg = dict(root=str(corpus_dir), motion_space="vertices", crop_frames=None)
    plain = MotionDataset(Corpus(DataConfig(**cfg)), "train", train=True)[0]["motion"]
    whole = MotionDataset(Corpus(DataConfig(**cfg, quiet_lead_in=1.0)), "train", train=True)[0]["motion"]
    assert whole.shape[0] == plain.shape[0] + 18
    assert torch.equal(whole[18:], plain) and torch.equal(whole[:18], plain[:1].expand(18, -1))
    cropped = MotionDataset(Corpus(DataConfig(**{**cfg, "crop_frames": 30}, quiet_lead_in=1.0)), "train", train=True)
    starts = set()
    for epoch in range(12):
        cropped.set_epoch(epoch)
        m = cropped[0]["motion"]
        assert m.shape[0] == 30
        found = [s for s in range(0, whole.shape[0] - 29, 3) if torch.equal(whole[s : s + 30], m)]
        assert found, f"epoch {epoch}: the crop is no window of the led-in motion"
        starts.add(found[0])
    assert min(starts) < 18, "some crop starts inside the lead-in"
