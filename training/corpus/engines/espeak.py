"""espeak-ng through its C library (``libespeak-ng.so.1``, ctypes): synchronous synthesis with
phoneme events (``espeakINITIALIZE_PHONEME_EVENTS`` | ``..._PHONEME_IPA``). Each event gives a
phoneme's IPA name and its first sample; a phoneme ends where the next one starts.

Isolation: the library carries state from one utterance to the next (the same text came out a
few samples longer or shorter on a second call), and Piper's phonemizer, a second copy of
espeak-ng in the same process, changes it too. So ``synthesize`` sends its batch to a fresh
interpreter (``python -m`` this module), which forks one child per utterance from its pristine
state: a job's audio depends on the job only.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..arpabet import SIL, Segment, merge_silences, tidy
from ..audio import to_16k
from . import EngineMissing, Job, Result
from .ipa import split_duration, unit_phones

EVENT_LIST_TERMINATED, EVENT_WORD, EVENT_END, EVENT_MSG_TERMINATED, EVENT_PHONEME = 0, 1, 5, 6, 7
AUDIO_OUTPUT_SYNCHRONOUS = 2
INIT_PHONEME_EVENTS, INIT_PHONEME_IPA, INIT_DONT_EXIT = 0x0001, 0x0002, 0x8000
RATE, VOLUME, PITCH, RANGE = 1, 2, 3, 4
CHARS_UTF8 = 1
DEFAULT_WPM = 175


class _Id(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("unique_identifier", ctypes.c_uint),
                ("text_position", ctypes.c_int), ("length", ctypes.c_int),
                ("audio_position", ctypes.c_int), ("sample", ctypes.c_int),
                ("user_data", ctypes.c_void_p), ("id", _Id)]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int,
                             ctypes.POINTER(_Event))


class _Espeak:
    """The process-wide espeak-ng instance (the library is not re-entrant)."""

    def __init__(self) -> None:
        name = ctypes.util.find_library("espeak-ng") or "libespeak-ng.so.1"
        try:
            self.lib = ctypes.CDLL(name)
        except OSError as e:
            raise EngineMissing("libespeak-ng is not installed (apt-get install espeak-ng)") from e
        self.rate = self.lib.espeak_Initialize(
            AUDIO_OUTPUT_SYNCHRONOUS, 0, None, INIT_PHONEME_EVENTS | INIT_PHONEME_IPA | INIT_DONT_EXIT)
        if self.rate <= 0:
            raise EngineMissing("espeak_Initialize failed")
        self.chunks: list[bytes] = []
        self.events: list[tuple[int, str]] = []
        self._cb = _CALLBACK(self._callback)
        self.lib.espeak_SetSynthCallback(self._cb)
        self.lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]

    def _callback(self, wav, n, ev) -> int:
        if n > 0:
            self.chunks.append(ctypes.string_at(wav, n * 2))
        i = 0
        while ev[i].type != EVENT_LIST_TERMINATED:
            e = ev[i]
            if e.type == EVENT_PHONEME:
                self.events.append((int(e.sample), e.id.string.decode("utf-8", "replace")))
            i += 1
        return 0

    def synth(self, text: str, voice: str, wpm: int, pitch: int, prange: int) -> tuple[np.ndarray, list]:
        self.chunks, self.events = [], []
        if self.lib.espeak_SetVoiceByName(voice.encode()) != 0:
            raise ValueError(f"unknown espeak-ng voice {voice!r}")
        self.lib.espeak_SetParameter(RATE, int(wpm), 0)
        self.lib.espeak_SetParameter(PITCH, int(pitch), 0)
        self.lib.espeak_SetParameter(RANGE, int(prange), 0)
        data = text.encode("utf-8")
        self.lib.espeak_Synth(data, len(data) + 1, 0, 1, 0, CHARS_UTF8, None, None)
        self.lib.espeak_Synchronize()
        pcm = np.frombuffer(b"".join(self.chunks), "<i2").astype(np.float32) / 32768.0
        return pcm, list(self.events)


_INSTANCE: _Espeak | None = None


def instance() -> _Espeak:
    global _INSTANCE
    if _INSTANCE is None:
        _INSTANCE = _Espeak()
    return _INSTANCE


def available() -> bool:
    try:
        instance()
        return True
    except EngineMissing:
        return False


def parse_events(events: list[tuple[int, str]], n_samples: int, rate: int) -> list[Segment]:
    """(first sample, IPA phoneme) events -> ARPAbet segments. A phoneme lasts until the next
    event; names with no ARPAbet phone (pauses ``_``, marks) become silence; an IPA name with
    several phones (``aɪə``) shares its span."""
    segs: list[Segment] = []
    ev = sorted(events, key=lambda e: e[0])
    t0 = ev[0][0] if ev else n_samples
    if t0 > 0:
        segs.append(Segment(0.0, t0 / rate, SIL))
    for k, (sample, name) in enumerate(ev):
        end = ev[k + 1][0] if k + 1 < len(ev) else n_samples
        if end <= sample:
            continue
        a, b = sample / rate, end / rate
        phones = unit_phones(name)
        if not phones:
            segs.append(Segment(a, b, SIL))
        else:
            segs += [Segment(x, y, p) for x, y, p in split_duration(a, b, phones)]
    return merge_silences(segs)


def events_text(events: list[tuple[int, str]]) -> str:
    return " ".join(f"{name or '_'}@{sample}" for sample, name in events)


def parse_events_text(text: str) -> list[tuple[int, str]]:
    """Inverse of :func:`events_text` (``name@sample`` tokens), for captured output."""
    out = []
    for tok in text.split():
        name, sample = tok.rsplit("@", 1)
        out.append((int(sample), name))
    return out


def settings(job: Job) -> tuple[int, int, int]:
    """(words per minute, pitch 0-100, range 0-100). espeak's pitch parameter is roughly
    (measured): 50 is the voice's base, about 6 steps a semitone."""
    wpm = int(round(DEFAULT_WPM / job.stretch))
    pitch = int(round(np.clip(50 + 6.0 * job.semitones, 0, 100)))
    prange = int(round(np.clip(50 * job.pitch_range, 0, 100)))
    return wpm, pitch, prange


def forked(fn, *args):
    """``fn(*args)`` run in a forked child; its result (or its error, re-raised here) comes back
    pickled through a pipe, and this process's state is left as it was."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller's code
        status = 1
        try:
            os.close(r)
            try:
                payload = pickle.dumps((True, fn(*args)))
            except Exception as e:  # noqa: BLE001 - sent to the parent, which raises it
                payload = pickle.dumps((False, str(e)))
            with os.fdopen(w, "wb") as f:
                f.write(payload)
            status = 0
        finally:
            os._exit(status)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        data = f.read()
    _, code = os.waitpid(pid, 0)
    if not data:
        raise RuntimeError(f"the espeak-ng child process died (wait status {code})")
    ok, value = pickle.loads(data)
    if not ok:
        raise ValueError(value)
    return value


def synth_isolated(requests: list[tuple]) -> tuple[int, list[tuple[np.ndarray, list]]]:
    """``(text, voice, wpm, pitch, range)`` requests → the library's rate and ``(pcm, events)``
    each, synthesised by a fresh interpreter running this module (see the module doc)."""
    package_root = Path(__file__).resolve().parents[__name__.count(".")]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(package_root), os.environ.get("PYTHONPATH")])))
    r = subprocess.run([sys.executable, "-m", __name__], input=pickle.dumps(requests), capture_output=True, env=env)
    if r.returncode != 0 or not r.stdout:
        raise RuntimeError(f"the espeak-ng worker failed (exit {r.returncode}): {r.stderr.decode(errors='replace')[-2000:]}")
    ok, value = pickle.loads(r.stdout)
    if not ok:
        raise ValueError(value)
    return value


def synthesize(jobs: list[Job], workdir: Path) -> list[Result]:
    rate, outputs = synth_isolated([(job.text, job.voice, *settings(job)) for job in jobs])
    results = []
    for job, (pcm, events) in zip(jobs, outputs):
        audio = to_16k(pcm, rate, workdir, job.key or "espeak")
        segs = parse_events(events, len(pcm), rate)
        results.append(Result(audio, tidy(segs, len(audio) / 16000), events_text(events)))
    return results


def _worker() -> None:
    """``python -m`` this module: pickled requests on stdin → pickled ``(True, (rate, outputs))``
    or ``(False, message)`` on stdout."""
    requests = pickle.loads(sys.stdin.buffer.read())
    try:
        es = instance()
        reply = (True, (es.rate, [forked(es.synth, *req) for req in requests]))
    except Exception as e:  # noqa: BLE001 - the parent raises it, naming the voice
        reply = (False, str(e))
    sys.stdout.buffer.write(pickle.dumps(reply))


if __name__ == "__main__":
    _worker()
