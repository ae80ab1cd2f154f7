"""Streaming distillation of the Whisper front end (facetalk_train.distill_whisper): windows, which
recordings are read, who learns, that distillation moves the student towards the teacher, and the
files it writes."""

import io
import json
import subprocess
import tarfile

import numpy as np
import pytest
import torch

from facetalk_train import distill_whisper as dw
from facetalk_train import whisper as fw
from test_whisper import signal, tiny_config, tiny_encoder


def test_pack_cuts_clips_in_order_into_whole_windows():
    rate = fw.SAMPLE_RATE
    clips = [np.full(rate, 1.0, np.float32), np.full(2 * rate, 2.0, np.float32), np.full(rate // 2, 3.0, np.float32)]
    windows = dw.pack(clips, seconds=1.5)
    assert [len(w) for w in windows] == [int(1.5 * rate)] * 2 + [rate // 2]
    assert np.array_equal(np.concatenate(windows), np.concatenate(clips))
    # a tail shorter than a third of a window is dropped
    assert [len(w) for w in dw.pack(clips[:2], seconds=2.5)] == [int(2.5 * rate)]
    assert dw.pack([], seconds=1.0) == []


def test_quiet_windows_put_silence_and_low_noise_in_and_add_quiet_only_windows():
    rate = fw.SAMPLE_RATE
    n = int(dw.WINDOW_SECONDS * rate)
    windows = [np.full(n, 0.5, np.float32) for _ in range(60)]
    out = dw.with_quiet(windows, seed=3)
    assert len(out) == 60 + round(dw.QUIET_ONLY_SHARE * 60)
    assert all(len(w) == n for w in out)
    speech = [float(np.mean(w == 0.5)) for w in out[:60]]
    assert all(s >= 0.5 for s in speech)  # a lead of at most 8 s and a gap of at most 4 s
    touched = sum(s < 1.0 for s in speech)
    assert 0.4 * 60 <= touched <= 0.8 * 60  # P(lead or gap) = 1 - 0.6 * 0.7 = 0.58
    leads = [w for w in out[:60] if w[0] != 0.5]
    assert leads and all(np.all(np.abs(w[:rate // 2]) < 0.5) for w in leads)  # at least 0.5 s of quiet
    for w in out[60:]:  # quiet throughout: below −40 dBFS RMS
        assert np.sqrt(np.mean(w.astype(np.float64) ** 2)) < 10 ** (-40 / 20)
    assert all(np.array_equal(a, b) for a, b in zip(out, dw.with_quiet(windows, seed=3)))
    assert np.array_equal(windows[0], np.full(n, 0.5, np.float32))  # the input is not changed


def test_quiet_is_digital_silence_or_noise_at_the_drawn_level():
    rng = np.random.default_rng(0)
    levels = []
    for _ in range(30):
        q = dw.quiet(16000, rng).astype(np.float64)
        levels.append(-np.inf if not q.any() else 20 * np.log10(np.sqrt(np.mean(q ** 2))))
    silent = [x for x in levels if x == -np.inf]
    noisy = [x for x in levels if x != -np.inf]
    assert silent and noisy
    assert all(dw.QUIET_DBFS[0] - 0.1 <= x <= dw.QUIET_DBFS[1] + 0.1 for x in noisy)


def wav_bytes(seconds, rate=8000):
    out = subprocess.run(["sox", "-n", "-r", str(rate), "-b", "16", "-c", "1", "-t", "wav", "-", "synth",
                          str(seconds), "sine", "300"], capture_output=True, check=True).stdout
    return out


def test_archive_clips_reads_the_folder_in_order_and_leaves_out_validation_recordings():
    source = dw.UnlabelledSource("x", "some_archive", "sounds/x", "speaker", "licence")
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        for name, seconds in (("./sounds/x/b.wav", 0.2), ("./sounds/x/a.wav", 0.1), ("./sounds/x/held.wav", 0.3),
                              ("./sounds/y/other.wav", 0.4), ("./sounds/x/notes.txt", 0.0)):
            data = wav_bytes(seconds) if name.endswith(".wav") else b"text"
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    buf.seek(0)
    with tarfile.open(fileobj=buf) as tar:
        clips = dw.archive_clips(tar, source, {("some_archive", "sounds/x/held.wav")})
    # a.wav then b.wav, resampled to 16 kHz; held.wav, the other folder and the text file are not read
    assert [len(c) for c in clips] == [int(0.1 * fw.SAMPLE_RATE), int(0.2 * fw.SAMPLE_RATE)]


def test_no_distillation_source_holds_a_validation_recording():
    from training.real_speech.sources import RECORDINGS

    for s in dw.UNLABELLED_SOURCES:
        assert s.archive in dw.ARCHIVES, s.name
        held = [r.name for r in RECORDINGS if r.archive == s.archive and r.audio.startswith(s.folder + "/")]
        assert not held, (s.name, held)  # e.g. Allison Smith's prompts: the selection split's speaker


def test_the_teacher_sees_the_whole_window_and_only_the_students_blocks_learn():
    enc = tiny_encoder()
    teacher, student = dw.load_encoders(enc.state_dict(), tiny_config())
    assert teacher.cfg.left_context is None and teacher.cfg.lookahead_frames is None
    assert (student.cfg.left_context, student.cfg.lookahead_frames) == (5, 1)
    assert not any(p.requires_grad for p in teacher.parameters())
    learns = {n for n, p in student.named_parameters() if p.requires_grad}
    assert learns and all(n.startswith(("blocks.", "ln_post.")) for n in learns)
    assert "conv1.weight" not in learns


def test_distillation_moves_the_banded_student_towards_the_full_window():
    torch.manual_seed(0)
    teacher, student = dw.load_encoders(tiny_encoder().state_dict(), tiny_config())
    windows = [signal(0.6, seed=i).numpy() for i in range(3)]
    mel = dw.mels(windows, student.mel_filters)
    target = dw.targets(teacher, mel)
    before = dw.distance(student, mel, target)
    assert before["relative_mse"] > 0.01  # the band changes the hidden states
    history = dw.distill(student, mel, target, steps=100, lr=3e-3, seed=0, log=lambda _: None)
    after = dw.distance(student, mel, target)
    assert after["relative_mse"] < 0.8 * before["relative_mse"]
    assert after["cosine"] > before["cosine"]
    assert history[-1]["step"] == 100


def test_the_student_is_written_in_float16_values_and_loads_as_a_front_end(tmp_path):
    _, student = dw.load_encoders(tiny_encoder().state_dict(), tiny_config())
    out = tmp_path / "w" / "student.safetensors"
    dw.save_student(student, out, {"steps": 0})
    state = fw.read_weights(str(out))
    for name, value in student.state_dict().items():
        assert torch.equal(state[name], value.to(torch.float16).to(torch.float32)), name
    loaded = fw.WhisperEncoder.load(tiny_config(weights=str(out)))
    x = signal(0.5).numpy()
    assert loaded.features(x).shape == (fw.num_frames(len(x)), 16)
    assert json.loads(out.with_suffix(".json").read_text()) == {"steps": 0}
    assert sorted(p.name for p in out.parent.iterdir()) == ["student.json", "student.safetensors"]


def test_undecodable_audio_is_an_error_naming_the_format():
    with pytest.raises(ValueError, match="wav"):
        dw.decode(b"not a wav file at all", ".wav")
