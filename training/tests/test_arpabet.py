import pytest

from training.corpus.arpabet import (PHONES, SIL, Segment, from_tsv, normalise, scale, tidy,
                                     to_tsv)


def test_39_phones_and_normalise():
    assert len(set(PHONES)) == 39
    assert normalise("ah0") == "AH"
    assert normalise("UW1") == "UW"
    for s in ("pau", "sp", "SIL", "h#"):
        assert normalise(s) == SIL
    with pytest.raises(ValueError):
        normalise("XX")


def test_tidy_fills_gaps_clips_and_merges():
    segs = [Segment(0.1, 0.2, "B"), Segment(0.25, 0.3, SIL), Segment(0.3, 0.5, SIL),
            Segment(0.5, 0.9, "AA")]
    out = tidy(segs, 0.8)
    assert out[0] == Segment(0.0, 0.1, SIL)
    assert [s.phone for s in out] == [SIL, "B", SIL, "AA"]
    assert out[-1].end == 0.8
    assert all(a.end == b.start for a, b in zip(out, out[1:]))


def test_tsv_round_trip_and_scale():
    segs = [Segment(0.0, 0.2, SIL), Segment(0.2, 0.31, "M"), Segment(0.31, 0.5, "OW")]
    text = to_tsv(segs, "a comment")
    assert text.startswith("# a comment\n")
    assert from_tsv(text) == segs
    s2 = scale(segs, 1 / 1.1)
    assert s2[-1].end == pytest.approx(0.5 / 1.1)
