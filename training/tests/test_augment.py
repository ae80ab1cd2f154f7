import random

import numpy as np
import pytest

from training.corpus import augment
from training.corpus.arpabet import SIL, Segment
from training.corpus.audio import RATE

pytestmark = pytest.mark.skipif(not __import__("shutil").which("sox"), reason="sox not installed")


def tone(seconds=1.0, f=220.0):
    t = np.arange(int(seconds * RATE)) / RATE
    x = 0.3 * np.sin(2 * np.pi * f * t) * (t > 0.2)
    return x.astype(np.float32), [Segment(0, 0.2, SIL), Segment(0.2, seconds, "AA")]


@pytest.mark.parametrize("factor", [0.85, 1.15])
def test_tempo_rescales_timings_exactly(tmp, factor):
    x, segs = tone()
    y, s2 = augment.apply(x, segs, [{"type": "tempo", "factor": factor}], tmp)
    assert len(y) == round(len(x) / factor)
    assert s2[-1].end == pytest.approx(len(y) / RATE)
    assert s2[1].start == pytest.approx(0.2 * len(y) / len(x))


def test_pitch_keeps_length_and_timing(tmp):
    x, segs = tone()
    y, s2 = augment.apply(x, segs, [{"type": "pitch", "semitones": 4.0}], tmp)
    assert len(y) == len(x) and s2 == segs
    # the tone is 4 semitones up
    spec = np.abs(np.fft.rfft(y[RATE // 2:]))
    f = np.fft.rfftfreq(len(y) - RATE // 2, 1 / RATE)[spec.argmax()]
    assert f == pytest.approx(220 * 2 ** (4 / 12), rel=0.03)


def test_noise_at_snr(tmp):
    x, segs = tone()
    step = {"type": "noise", "snr_db": 10.0, "color": "white", "seed": 3}
    y, _ = augment.apply(x, segs, [step], tmp)
    noise = y - x
    snr = 10 * np.log10(augment.speech_power(x) / np.mean(noise ** 2))
    assert snr == pytest.approx(10.0, abs=0.5)


def test_telephone_band(tmp):
    rng = np.random.default_rng(0)
    x = (0.1 * rng.standard_normal(RATE)).astype(np.float32)
    y, _ = augment.apply(x, [Segment(0, 1.0, "S")], [{"type": "band", "kind": "telephone"}], tmp)
    spec = np.abs(np.fft.rfft(y)) ** 2
    f = np.fft.rfftfreq(len(y), 1 / RATE)
    assert spec[f > 4200].sum() < 0.01 * spec[(f > 400) & (f < 3200)].sum()


def test_draw_is_seeded_and_in_range():
    a = [augment.draw(random.Random(5)) for _ in range(3)]
    assert a[0] == a[1] == a[2]
    steps = [s for k in range(300) for s in augment.draw(random.Random(k))]
    for s in steps:
        if s["type"] == "noise":
            assert 5 <= s["snr_db"] <= 40
        if s["type"] == "pitch":
            assert -4 <= s["semitones"] <= 4
        if s["type"] == "tempo":
            assert 0.85 <= s["factor"] <= 1.15
    assert {s["type"] for s in steps} == set(augment.ORDER)
