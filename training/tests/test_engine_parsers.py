"""Each engine's timing parser on output captured from the engine (text: "Joy measured the huge
blue boot.")."""

import json

import pytest

from training.corpus.arpabet import SIL
from training.corpus.engines import espeak, festival, flite, piper
from training.corpus.engines.festvox_phones import segments_from_ends, to_arpabet
from training.corpus.engines.ipa import tokenise, unit_phones

WORDS = ["JH", "OY", "M", "EH", "ZH", "ER", "D", "DH", "AH", "HH", "Y", "UW", "JH", "B", "L",
         "UW", "B", "UW", "T"]

FLITE_PSDUR = ("pau:0.225 jh:0.302 oy:0.427 m:0.538 eh:0.634 zh:0.735 er:0.809 d:0.903 dh:0.937 "
               "ax:0.972 hh:1.022 y:1.171 uw:1.348 jh:1.484 b:1.547 l:1.588 uw:1.621 b:1.688 "
               "uw:1.795 t:1.872 pau:2.016 \n")
FESTIVAL_SEGMENTS = ("pau\t0.200000\njh\t0.291794\noy\t0.460974\nm\t0.549224\neh\t0.643855\n"
                     "zh\t0.699096\ner\t0.738561\nr\t0.778025\nd\t0.812709\ndh\t0.834975\n"
                     "ax\t0.898301\nhh\t0.952729\ny\t0.982084\nuw\t1.049456\njh\t1.141209\n"
                     "b\t1.207122\nl\t1.243207\nuw\t1.338027\nb\t1.435922\nuw\t1.609403\n"
                     "t\t1.712044\npau\t2.120044")
ESPEAK_EVENTS = ("dʒ@286 ɔɪ@926 m@4898 ɛ@6498 ʒ@8162 ɚ@9378 d@11234 ð@13506 ə@14530 h@15866 "
                 "j@17042 uː@18578 dʒ@20050 b@23837 l@24221 uː@25885 b@27805 uː@29917 t@34834 "
                 "@35832 @35986")
PIPER_ALIGNMENTS = json.dumps([[
    ["^", 768], ["d", 1024], ["ʒ", 1024], ["ˈ", 1792], ["ɔ", 1536], ["ɪ", 1280], [" ", 1536],
    ["m", 512], ["ˈ", 2048], ["ɛ", 1280], ["ʒ", 1280], ["ɚ", 1024], ["d", 1024], [" ", 768],
    ["ð", 1024], ["ə", 1024], [" ", 1024], ["h", 1024], ["j", 768], ["ˈ", 1024], ["u", 1280],
    ["ː", 768], ["d", 768], ["ʒ", 1280], [" ", 1792], ["b", 768], ["l", 1536], ["ˈ", 768],
    ["u", 768], ["ː", 512], [" ", 1536], ["b", 1280], ["ˈ", 1024], ["u", 1536], ["ː", 768],
    ["t", 2048], [".", 2048], ["$", 1280]]])


def phones(segs):
    return [s.phone for s in segs if s.phone != SIL]


def contiguous(segs):
    return all(abs(a.end - b.start) < 1e-9 for a, b in zip(segs, segs[1:]))


def test_flite_psdur():
    pairs = flite.parse_psdur(FLITE_PSDUR)
    assert pairs[0] == ("pau", 0.225) and pairs[-1] == ("pau", 2.016)
    segs = segments_from_ends(pairs)
    assert phones(segs) == WORDS
    assert segs[0].phone == SIL and segs[0].end == 0.225
    assert segs[1].start == 0.225 and segs[1].end == 0.302
    assert contiguous(segs)


def test_festival_segment_relation():
    segs = segments_from_ends(festival.parse_segments(FESTIVAL_SEGMENTS))
    # festival's lexicon gives "measured" as m eh zh er r d
    assert phones(segs) == WORDS[:6] + ["R"] + WORDS[6:]
    assert segs[-1].end == pytest.approx(2.120044)
    assert contiguous(segs)


def test_festvox_phone_map():
    assert to_arpabet("ax") == ("AH",)
    assert to_arpabet("axr") == ("ER",)
    assert to_arpabet("dx") == ("D",)
    assert to_arpabet("pau") == ()
    with pytest.raises(ValueError):
        to_arpabet("qq")


def test_espeak_events():
    ev = espeak.parse_events_text(ESPEAK_EVENTS.replace(" @", " _@"))
    segs = espeak.parse_events(ev, 36000, 22050)
    assert phones(segs) == WORDS
    b = [s for s in segs if s.phone == "B"][0]
    assert b.start == pytest.approx(23837 / 22050) and b.end == pytest.approx(24221 / 22050)
    assert segs[0].phone == SIL and segs[0].end == pytest.approx(286 / 22050)
    assert segs[-1].phone == SIL and segs[-1].end == pytest.approx(36000 / 22050)
    assert contiguous(segs)


def test_piper_alignments():
    (toks,) = piper.parse_alignments_text(PIPER_ALIGNMENTS)
    segs = piper.parse_alignments(toks, 22050)
    assert phones(segs) == WORDS
    total = sum(n for _, n in toks)
    assert segs[-1].end == pytest.approx(total / 22050)
    # the stress mark's samples go to the vowel after it, the length mark's to the vowel before,
    # d + ʒ join into JH with their summed samples
    oy = [s for s in segs if s.phone == "OY"][0]
    assert oy.dur == pytest.approx((1792 + 1536 + 1280) / 22050)
    jh = [s for s in segs if s.phone == "JH"][0]
    assert jh.start == pytest.approx(768 / 22050) and jh.dur == pytest.approx(2048 / 22050)
    assert contiguous(segs)


def test_piper_no_affricate_across_words():
    toks = [("^", 256), ("ɪ", 512), ("t", 512), (" ", 256), ("ʃ", 512), ("æ", 512), ("$", 256)]
    assert phones(piper.parse_alignments(toks, 22050)) == ["IH", "T", "SH", "AE"]


def test_ipa_units():
    assert unit_phones("aɪ") == ("AY",)
    assert unit_phones("ˈoʊ") == ("OW",)
    assert unit_phones("ɔːɹ") == ("AO", "R")
    assert unit_phones("n̩") == ("N",)
    assert unit_phones("_") == ()
    assert [u for u, _ in tokenise("tʃiːz")] == ["tʃ", "iː", "z"]
