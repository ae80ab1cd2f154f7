"""facetalk_train.validate_real: the metrics on constructed motion whose answer is known, and the
whole run on a tiny exported model over a tiny recording set."""

import json

import numpy as np
import pytest

from facetalk_train.arkit import JAW_OPEN
from facetalk_train.data import write_wav
from facetalk_train.evaluate import Rig
from facetalk_train import validate_real
from facetalk_train.validate_real import lip_motion, main, measure, quiet_rest, summarise, validate

REPO = __import__("pathlib").Path(__file__).resolve().parents[2]
FPS = 30
# sil, M, AA, sil, B, AE, sil: two bilabials, two open vowels, three pauses of >= 150 ms.
PHONES = [(0.0, 0.3, "sil"), (0.3, 0.4, "M"), (0.4, 0.6, "AA"), (0.6, 1.0, "sil"), (1.0, 1.1, "B"),
          (1.1, 1.3, "AE"), (1.3, 1.6, "sil")]
T = 48  # 1.6 s at 30 fps
PAUSE_FRAMES = 6 + 9 + 6  # each pause from 100 ms after its start: frames 3-8, 21-29, 42-47
ARKIT = {"motion_space": "arkit52", "fps": FPS}
REGIONS = {"lip_upper": [0, 1, 2], "lip_lower": [3, 4]}


def rig(rest_gap_m: float = 0.0) -> Rig:
    """Three upper-lip vertices over a two-vertex lower lip line (so the midline vertex is 10 mm from
    the nearest lower vertex but on the line); jawOpen = 1 lowers the lower lip by 20 mm."""
    neutral = np.array([[-0.01, 0, 0], [0, 0, 0], [0.01, 0, 0], [-0.01, -rest_gap_m, 0], [0.01, -rest_gap_m, 0]],
                       np.float32)
    deltas = np.zeros((52, 5, 3), np.float32)
    deltas[JAW_OPEN, 3:, 1] = -0.02
    return Rig(neutral, deltas)


def jaw_track(open_frames=(), value=0.6, base=0.0) -> np.ndarray:
    w = np.zeros((T, 52), np.float32)
    w[:, JAW_OPEN] = base
    w[list(open_frames), JAW_OPEN] = value
    return w


def score(weights, head=None, config=ARKIT):
    gap, jaw = lip_motion(weights, config, head or rig(), REGIONS)
    return summarise([measure(gap, jaw, PHONES, FPS)])


def test_ideal_system_closes_opens_and_rests():
    m = score(jaw_track([*range(12, 18), *range(33, 39)]))  # jaw open (12 mm) on AA and AE only
    assert (m["bilabial_closure"], m["open_vowel_opening"], m["pause_rest"]) == (1.0, 1.0, 1.0)
    assert (m["bilabials"], m["open_vowels"], m["pause_frames"]) == (2, 2, PAUSE_FRAMES)
    assert m["open_vowel_gap_mm"] == pytest.approx(12.0, abs=1e-3)
    assert m["open_vowel_by_phone"]["AA"] == {"n": 1, "opening": 1.0, "gap_mm": pytest.approx(12.0, abs=1e-3)}
    assert m["bilabial_by_phone"] == {"B": {"n": 1, "closure": 1.0}, "M": {"n": 1, "closure": 1.0}}
    assert m["pause_jaw_open"] == 0.0


def test_closure_is_counted_per_bilabial_phone():
    m = score(jaw_track([*range(8, 13)]))  # the jaw opens (12 mm) over M (frames 9-11) ± 1 frame
    assert m["bilabial_closure"] == 0.5
    assert m["bilabial_by_phone"] == {"B": {"n": 1, "closure": 1.0}, "M": {"n": 1, "closure": 0.0}}


def test_neutral_system_closure_depends_on_the_rest_seal():
    sealed = score(jaw_track())
    assert (sealed["bilabial_closure"], sealed["open_vowel_opening"], sealed["pause_rest"]) == (1.0, 0.0, 1.0)
    unsealed = score(jaw_track(), rig(rest_gap_m=0.0015))  # lips 1.5 mm apart at rest
    assert (unsealed["bilabial_closure"], unsealed["open_vowel_opening"], unsealed["pause_rest"]) == (0.0, 0.0, 1.0)
    assert unsealed["open_vowel_gap_mm"] == pytest.approx(1.5, abs=1e-3)


def test_always_open_system_never_closes_or_rests():
    m = score(jaw_track(base=0.5))  # 10 mm everywhere
    assert (m["bilabial_closure"], m["open_vowel_opening"], m["pause_rest"]) == (0.0, 1.0, 0.0)
    assert m["pause_jaw_open"] == pytest.approx(0.5)
    # Lips shut but the jaw open in the pauses is not rest either.
    w = jaw_track(base=0.3)
    gap, _ = lip_motion(jaw_track(), ARKIT, rig(), REGIONS)
    assert summarise([measure(gap, w[:, JAW_OPEN], PHONES, FPS)])["pause_rest"] == 0.0


def test_vertex_system_matches_its_arkit_twin():
    head = rig()
    weights = jaw_track([*range(12, 18)])
    offsets = (head.deform(weights) - head.neutral[None]).reshape(T, -1)
    m = score(offsets, head, {"motion_space": "vertices", "fps": FPS})
    assert (m["bilabial_closure"], m["open_vowel_opening"], m["pause_rest"]) == (1.0, 0.5, 1.0)
    assert m["pause_jaw_open"] is None
    with pytest.raises(ValueError, match="vertices"):
        score(offsets[:, :6], head, {"motion_space": "vertices", "fps": FPS})


def test_a_model_blendshape_order_is_mapped_to_the_rig():
    from facetalk_train.arkit import ARKIT_NAMES
    names = list(reversed(ARKIT_NAMES))
    weights = jaw_track([*range(12, 18), *range(33, 39)])[:, ::-1]
    m = score(weights, config=dict(ARKIT, blendshape_names=names))
    assert m["open_vowel_opening"] == 1.0


@pytest.fixture
def real_set(tmp_path):
    """Two 1.6 s noise 'recordings' with the phones above, of two sources and alignment kinds."""
    rng = np.random.default_rng(0)
    (tmp_path / "audio").mkdir()
    (tmp_path / "phones").mkdir()
    manifest = []
    for name, kind, source in (("a", "shipped", "LibriVox"), ("b", "automatic", "Asterisk")):
        write_wav(tmp_path / "audio" / f"{name}.wav", (0.1 * rng.standard_normal(25600)).astype(np.float32))
        (tmp_path / "phones" / f"{name}.tsv").write_text(
            f"# {name}: test\n" + "".join(f"{a:.4f}\t{b:.4f}\t{p}\n" for a, b, p in PHONES))
        manifest.append({"name": name, "source": source, "alignment": kind, "audio": f"audio/{name}.wav",
                         "phones": f"phones/{name}.tsv", "duration_s": 1.6})
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    np.savez(tmp_path / "rig.npz", neutral=rig().neutral, deltas=rig().deltas)
    (tmp_path / "regions.json").write_text(json.dumps(REGIONS))
    return tmp_path


def test_run_over_a_set_with_an_exported_model(real_set):
    res = validate({"tiny": REPO / "tests/fixtures/model/tiny_two_stage"}, real_set, rig(), REGIONS, by_file=True)
    r = res["systems"]["tiny"]
    assert set(r["by_alignment"]) == {"shipped", "automatic"}
    assert set(r["by_source"]) == {"LibriVox", "Asterisk"}
    assert set(r["by_file"]) == {"a", "b"}
    assert (r["overall"]["recordings"], r["overall"]["bilabials"], r["overall"]["open_vowels"]) == (2, 4, 4)
    assert r["overall"]["pause_frames"] == 2 * PAUSE_FRAMES
    assert r["by_file"]["a"]["bilabials"] == 2 and 0.0 <= r["overall"]["pause_rest"] <= 1.0
    assert res["settings"]["styles"]["tiny"] == "style0"
    assert 0.0 <= r["overall"]["quiet_rest"] <= 1.0 and len(r["quiet"]["cases"]) == 4


def test_cli_writes_the_results_and_reports_bad_input(real_set, capsys):
    out = real_set / "results" / "real_speech.json"
    argv = ["--data", str(real_set), "--system", f"tiny={REPO / 'tests/fixtures/model/tiny_two_stage'}",
            "--rig", str(real_set / "rig.npz"), "--regions", str(real_set / "regions.json"), "--out", str(out)]
    main(argv)
    assert json.loads(out.read_text())["systems"]["tiny"]["overall"]["recordings"] == 2
    assert "by_file" not in json.loads(out.read_text())["systems"]["tiny"]
    assert "tiny" in capsys.readouterr().out
    (real_set / "manifest.json").write_text(json.dumps([{"name": "a"}]))
    with pytest.raises(SystemExit, match="no 'source'"):
        main(argv)


def test_quiet_rest_measures_every_quiet_case_and_fails_a_face_that_does_not_rest(monkeypatch):
    rate, speech = 16000, np.full(16000, 0.1, np.float32)  # 1 s of "speech"
    cases = validate_real.quiet_cases(speech, rate)
    assert set(cases) == {"digital silence", "white noise -60 dBFS", "white noise -80 dBFS",
                          "digital silence after speech"}
    for case, (audio, from_s) in cases.items():
        assert len(audio) == 2 * rate + (len(speech) if "after" in case else 0)
        quiet = audio[int(from_s * rate):]
        assert np.sqrt(np.mean(quiet.astype(np.float64) ** 2)) < 10 ** (-59 / 20), case
    config = ARKIT

    def face(jaw_in_quiet):  # jawOpen 0.5 while "speaking", then jaw_in_quiet
        def animate(model, cfg, audio, style):
            t = len(audio) * FPS // rate
            w = np.zeros((t, 52), np.float32)
            w[:, JAW_OPEN] = jaw_in_quiet
            if len(audio) > 2 * rate:
                w[: len(speech) * FPS // rate, JAW_OPEN] = 0.5
            return w
        return animate

    monkeypatch.setattr(validate_real, "animate", face(0.0))
    rests = quiet_rest(None, config, 0, rig(), REGIONS, speech)
    assert rests["rest"] == 1.0
    after = rests["cases"]["digital silence after speech"]
    assert after["frames"] == 2 * FPS - 3 and after["jaw_open_max"] == 0.0  # its first 100 ms left out
    assert rests["cases"]["digital silence"]["frames"] == 2 * FPS
    monkeypatch.setattr(validate_real, "animate", face(0.25))  # 5 mm apart: not at rest
    rests = quiet_rest(None, config, 0, rig(), REGIONS, speech)
    assert rests["rest"] == 0.0 and rests["cases"]["white noise -80 dBFS"]["jaw_open_max"] == 0.25


def test_the_phone_animator_reference_follows_the_recordings_timings(real_set):
    from conftest import animator_or_skip
    from facetalk_train.arkit import MOUTH_CLOSE
    binary = animator_or_skip()
    head = rig()
    head.deltas[MOUTH_CLOSE, 3:, 1] = 0.02  # mouthClose undoes jawOpen's drop of the lower lip
    res = validate({}, real_set, head, REGIONS, phone_animator=binary)
    m = res["systems"][validate_real.PHONE_ANIMATOR]["overall"]
    assert (m["recordings"], m["bilabials"], m["open_vowels"]) == (2, 4, 4)
    assert (m["bilabial_closure"], m["open_vowel_opening"]) == (1.0, 1.0)
    assert m["pause_rest"] >= 0.9 and "quiet_rest" not in m
    with pytest.raises(ValueError, match="animate"):
        validate({}, real_set, head, REGIONS, phone_animator=real_set / "manifest.json")
