import numpy as np
import pytest

from training.corpus import checks
from training.corpus.arpabet import Segment, from_tsv
from training.corpus.audio import read_wav

from conftest import REPO


def hello():
    x, rate = read_wav(REPO / "assets/samples/hello.wav")
    return x, rate, from_tsv((REPO / "assets/samples/hello.tsv").read_text())


def test_onsets_agree_on_the_shipped_sample():
    x, rate, segs = hello()
    r = checks.check_onsets([(x, rate, segs)])
    assert r["clear"] >= 2 and r["ok"], r


def test_onset_check_catches_shifted_timings():
    x, rate, segs = hello()
    shifted = [Segment(s.start + 0.08, s.end + 0.08, s.phone) for s in segs]
    assert not checks.check_onsets([(x, rate, shifted)])["ok"]


def test_weights_check():
    assert checks.check_weights(np.full((3, 52), 0.5, np.float32))["ok"]
    assert not checks.check_weights(np.full((3, 52), 1.2, np.float32))["ok"]
    bad = np.zeros((3, 52), np.float32)
    bad[1, 4] = np.nan
    assert not checks.check_weights(bad)["ok"]


def test_lip_contact_on_the_head():
    from training.corpus import head
    h = head.load()
    regions = checks.load_regions(head.DEFAULT_REGIONS)
    w = np.zeros((30, 52))
    w[10:20, h.names.index("jawOpen")] = 0.6  # open on frames 10..19, closed elsewhere
    verts = h.vertices(w)
    assert verts.shape == (30, 3 * h.n_vertices) and verts.dtype == np.float32
    op = checks.lip_opening(verts, regions)
    assert op[0] == pytest.approx(0, abs=0.0005) and op[15] > 0.01
    segs = [Segment(0.0, 0.3, "M"), Segment(0.3, 0.7, "AA"), Segment(0.7, 1.0, "B")]
    assert checks.check_bilabials([(segs, verts)], regions, 30)["ok"]
    # a bilabial over the open frames is caught
    segs = [Segment(0.0, 0.34, "AA"), Segment(0.34, 0.6, "P"), Segment(0.6, 1.0, "AA")]
    r = checks.check_bilabials([(segs, verts)], regions, 30)
    assert not r["ok"] and r["missed"] == 1
