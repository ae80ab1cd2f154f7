"""The real-speech tooling (training/real_speech): alignment formats to phone timings, the .deb
reader and transcript normalisation, on tiny synthetic inputs written here (offline)."""

import io
import json
import tarfile

import pytest

from training.corpus.arpabet import SIL, Segment, from_tsv, to_tsv
from training.real_speech.align import words
from training.real_speech.fetch import open_archive
from training.real_speech.phones import phone, read_alignment

TEXTGRID_LONG = """File type = "ooTextFile"
Object class = "TextGrid"

xmin = 0
xmax = 1.0
tiers? <exists>
size = 2
item []:
    item [1]:
        class = "IntervalTier"
        name = "words"
        xmin = 0
        xmax = 1.0
        intervals: size = 1
        intervals [1]:
            xmin = 0.1
            xmax = 0.8
            text = "map"
    item [2]:
        class = "IntervalTier"
        name = "phones"
        xmin = 0
        xmax = 1.0
        intervals: size = 4
        intervals [1]:
            xmin = 0
            xmax = 0.1
            text = ""
        intervals [2]:
            xmin = 0.1
            xmax = 0.3
            text = "M"
        intervals [3]:
            xmin = 0.3
            xmax = 0.6
            text = "AE1"
        intervals [4]:
            xmin = 0.6
            xmax = 0.8
            text = "P"
"""

# MFA's short format with its IPA phones (aspiration and length marks dropped).
TEXTGRID_SHORT_IPA = """File type = "ooTextFile"
Object class = "TextGrid"

0
1.0
<exists>
1
"IntervalTier"
"phones"
0
1.0
4
0
0.2
"pʰ"
0.2
0.5
"ɑː"
0.5
0.7
"m̩"
0.7
1.0
""
"""

HTS_LAB = """0 2000000 x^x-sil+b=aa@x
2000000 3000000 x^sil-b+aa=ax@1
3000000 6000000 sil^b-aa+ax=sil@1
6000000 7000000 b^aa-ax+sil=x@1
7000000 10000000 aa^ax-sil+x=x@x
"""

# pocketsphinx's alignment JSON as our aligner writes it: one object, the final </s> silence.
POCKETSPHINX_JSON = json.dumps({"t": "be", "w": [
    {"b": 0.0, "d": 0.2, "t": "be", "w": [{"b": 0.0, "d": 0.1, "t": "B"}, {"b": 0.1, "d": 0.1, "t": "IY"}]},
    {"b": 0.2, "d": 0.3, "t": "</s>", "w": [{"b": 0.2, "d": 0.3, "t": "SIL"}]}]})

# The same format as shipped with LibriVox in pocketsphinx's tests: begin/duration/probability,
# <sil> words between words, alternate pronunciations "word(2)".
LIBRIVOX_PHONE_JSON = (
    '{"b":0.000,"d":1.000,"p":1.000,"t":"he was","w":['
    '{"b":0.000,"d":0.210,"p":0.982,"t":"<sil>","w":[{"b":0.000,"d":0.210,"p":0.982,"t":"SIL"}]},'
    '{"b":0.210,"d":0.120,"p":0.991,"t":"he","w":[{"b":0.210,"d":0.060,"p":0.995,"t":"HH"},'
    '{"b":0.270,"d":0.060,"p":0.996,"t":"IY"}]},'
    '{"b":0.330,"d":0.230,"p":0.986,"t":"was(2)","w":[{"b":0.330,"d":0.080,"p":0.995,"t":"W"},'
    '{"b":0.410,"d":0.040,"p":0.998,"t":"AH"},{"b":0.450,"d":0.110,"p":0.993,"t":"Z"}]}]}\n')


def labels(segs):
    return [(round(s.start, 4), round(s.end, 4), s.phone) for s in segs]


def test_textgrid_long_format_fills_the_tail_with_silence():
    segs = read_alignment("textgrid", TEXTGRID_LONG, 1.0)
    assert labels(segs) == [(0, 0.1, SIL), (0.1, 0.3, "M"), (0.3, 0.6, "AE"), (0.6, 0.8, "P"), (0.8, 1.0, SIL)]


def test_textgrid_short_format_with_ipa_phones():
    segs = read_alignment("textgrid", TEXTGRID_SHORT_IPA, 1.0)
    assert labels(segs) == [(0, 0.2, "P"), (0.2, 0.5, "AA"), (0.5, 0.7, "M"), (0.7, 1.0, SIL)]


def test_textgrid_without_a_phone_tier_is_an_error():
    with pytest.raises(ValueError, match="phones"):
        read_alignment("textgrid", TEXTGRID_LONG.replace('"phones"', '"syllables"'), 1.0)
    with pytest.raises(ValueError, match="TextGrid"):
        read_alignment("textgrid", "not a textgrid", 1.0)


def test_hts_full_context_labels_in_100ns_units():
    segs = read_alignment("hts_lab", HTS_LAB, 1.0)
    assert labels(segs) == [(0, 0.2, SIL), (0.2, 0.3, "B"), (0.3, 0.6, "AA"), (0.6, 0.7, "AH"), (0.7, 1.0, SIL)]
    mono = read_alignment("hts_lab", "0 5000000 pau\n5000000 10000000 m\n", 1.2)
    assert labels(mono) == [(0, 0.5, SIL), (0.5, 1.0, "M"), (1.0, 1.2, SIL)]
    with pytest.raises(ValueError, match="line 1"):
        read_alignment("hts_lab", "0 5000000\n", 1.0)


def test_pocketsphinx_json_from_our_aligner_and_as_shipped_with_librivox():
    assert labels(read_alignment("pocketsphinx_json", POCKETSPHINX_JSON, 0.6)) == [
        (0, 0.1, "B"), (0.1, 0.2, "IY"), (0.2, 0.6, SIL)]
    segs = read_alignment("pocketsphinx_json", LIBRIVOX_PHONE_JSON, 1.0)
    assert [s.phone for s in segs] == [SIL, "HH", "IY", "W", "AH", "Z", SIL]
    assert segs[-1] == Segment(0.56, 1.0, SIL)
    assert all(a.end == b.start for a, b in zip(segs, segs[1:]))


def test_labels_and_errors():
    assert [phone(p) for p in ("AH0", "ax", "em", "sp", "", "tʃ", "ɫ", "aj")] == ["AH", "AH", "M", SIL, SIL, "CH", "L", "AY"]
    with pytest.raises(ValueError, match="ARPAbet"):
        phone("spn")
    with pytest.raises(ValueError, match="no phones"):
        read_alignment("hts_lab", "0 5000000 sil\n", 0.5)


def test_phone_file_round_trips_through_the_corpus_reader():
    segs = read_alignment("textgrid", TEXTGRID_LONG, 1.0)
    text = to_tsv(segs, "name: map")
    assert text.splitlines()[1] == "0.0000\t0.1000\tsil"
    assert from_tsv(text) == segs


def test_transcript_words_for_the_aligner():
    assert words("Press 1 to record, press 2 — Waldo’s PBX.") == \
        ["press", "one", "to", "record", "press", "two", "waldo's", "pbx"]


def test_deb_data_members(tmp_path):
    payload = io.BytesIO()
    with tarfile.open(fileobj=payload, mode="w:gz") as tar:
        info = tarfile.TarInfo("./usr/share/x.txt")
        info.size = 5
        tar.addfile(info, io.BytesIO(b"hello"))
    body = payload.getvalue()

    def member(name: str, data: bytes) -> bytes:
        header = f"{name:<16}{0:<12}{0:<6}{0:<6}{100644:<8}{len(data):<10}`\n".encode()
        return header + data + (b"\n" if len(data) % 2 else b"")

    deb = tmp_path / "x_1.0_all.deb"
    deb.write_bytes(b"!<arch>\n" + member("debian-binary", b"2.0\n") + member("control.tar.gz", b"abc")
                    + member("data.tar.gz", body))
    assert open_archive(deb).extractfile("./usr/share/x.txt").read() == b"hello"


def test_every_selection_source_has_recordings_and_no_recording_is_in_both_splits():
    """A misspelt selection source would quietly move its recordings into the test split; each one
    must name recordings, and no archive member may be in both splits."""
    from facetalk_train.validate_real import SELECTION_SOURCES
    from training.real_speech.sources import RECORDINGS

    sources = {r.source for r in RECORDINGS}
    assert set(SELECTION_SOURCES) <= sources
    selection = {(r.archive, r.audio) for r in RECORDINGS if r.source in SELECTION_SOURCES}
    test = {(r.archive, r.audio) for r in RECORDINGS if r.source not in SELECTION_SOURCES}
    assert selection and test and not selection & test
    assert len({r.name for r in RECORDINGS}) == len(RECORDINGS)
