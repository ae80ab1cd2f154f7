"""The committed two-minute sample corpus (tests/fixtures/corpus): layout, manifest, splits,
motion, timings against the audio, and lip contact in vertices derived from its motion."""

import json
from collections import defaultdict

import numpy as np
import pytest

from training.corpus import checks, head
from training.corpus.arpabet import PHONES
from training.corpus.layout import MANIFEST_FIELDS, Corpus
from training.corpus.voices import HELD_OUT_STYLES, HELD_OUT_VOICES, MOST_NATURAL

from conftest import SAMPLE


@pytest.fixture(scope="module")
def corpus():
    return Corpus(SAMPLE)


def test_layout_and_manifest(corpus):
    rows = corpus.rows.values()
    assert 100 <= sum(r["duration_s"] for r in rows) <= 150  # about two minutes
    assert len({r["voice"] for r in rows}) >= 12
    for r in rows:
        assert set(MANIFEST_FIELDS) - {"checks"} <= set(r)
        assert r["id"] == f"{r['speaker']}_{r['id'].rsplit('_', 1)[1]}"
        assert r["speaker"] == f"{r['voice']}__{r['style']}"
        for sub, ext in (("wav", "wav"), ("motion", "npy"), ("phones", "tsv")):
            assert (SAMPLE / sub / f"{r['id']}.{ext}").exists()
    assert corpus.template().shape == (corpus.meta["n_vertices"], 3)
    assert corpus.meta["names"] == head.load().names
    stats = json.loads((SAMPLE / "stats.json").read_text())
    assert stats["phones_covered"] == 39


def test_splits(corpus):
    sp = corpus.splits
    assert sorted(sum(sp.values(), [])) == sorted(corpus.rows)
    sent = {s: {corpus.rows[i]["sentence_id"] for i in ids} for s, ids in sp.items()}
    assert not (sent["train"] & sent["val"]) and not (sent["train"] & sent["test"])
    assert not (sent["val"] & sent["test"])
    assert not ((sent["train"] | sent["val"]) & sent["test_voices"])
    for i in sp["test_voices"]:
        r = corpus.rows[i]
        assert r["voice"] in HELD_OUT_VOICES or r["style"] in HELD_OUT_STYLES
    for s in ("train", "val", "test"):
        for i in sp[s]:
            r = corpus.rows[i]
            assert r["voice"] not in HELD_OUT_VOICES and r["style"] not in HELD_OUT_STYLES
    assert any(corpus.rows[i]["voice"] == MOST_NATURAL for i in sp["test_voices"])


def test_audio_motion_and_weights(corpus):
    for uid in corpus.ids():
        u = corpus[uid]
        assert u["rate"] == 16000 and u["audio"].ndim == 1
        assert np.abs(u["audio"]).max() <= 1.0
        m = u["motion"]
        assert m.dtype == np.float32 and m.shape == (u["frames"], 52)
        assert abs(len(m) - u["duration_s"] * 30) <= 2
        assert checks.check_weights(m)["ok"]
        segs = u["segments"]
        assert all(p.phone in PHONES or p.phone == "sil" for p in segs)
        assert segs[-1].end == pytest.approx(u["duration_s"], abs=1e-3)


def test_timings_agree_with_the_audio(corpus):
    """Voicing onsets within 30 ms, per engine, re-measured on the stored audio of utterances
    without added noise (tempo, pitch, gain, reverb and band-limiting keep the timing)."""
    items = defaultdict(list)
    for uid in corpus.ids():
        u = corpus[uid]
        if any(a["type"] == "noise" for a in u["augmentation"]):
            continue
        items[u["engine"]].append((u["audio"], 16000, u["segments"]))
    assert set(items) == {"flite", "festival", "espeak", "piper"}
    for engine, its in items.items():
        r = checks.check_onsets(its)
        assert r["ok"], (engine, r)


def test_every_bilabial_closes_the_lips(corpus):
    h = head.load()
    regions = checks.load_regions(head.DEFAULT_REGIONS)
    items = [(corpus[uid]["segments"], h.vertices(corpus[uid]["motion"])) for uid in corpus.ids()]
    r = checks.check_bilabials(items, regions, 30)
    assert r["bilabials"] >= 100 and r["ok"], r


def test_vertex_derivation_matches_the_glb_reader(corpus):
    """head.vertices (one matrix product) against render_preview.posed (per target, per
    primitive) on a few sample frames."""
    from training.assets.render_preview import load_head, posed
    prims, names = load_head(head.DEFAULT_GLB)
    h = head.load()
    m = corpus[corpus.ids()[0]]["motion"]
    for k in (0, len(m) // 3, len(m) // 2):
        ref = np.concatenate([posed(p, m[k].astype(np.float64))[0] for p in prims])
        np.testing.assert_allclose(h.vertices(m[k:k + 1])[0].reshape(-1, 3), ref, atol=2e-6)
    np.testing.assert_allclose(h.vertices(np.zeros((1, 52)))[0], corpus.template().ravel(), atol=1e-7)
