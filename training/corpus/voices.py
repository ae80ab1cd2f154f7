"""Voices (engine + voice + prosody ranges), animation styles, speakers and held-out choices.

A speaker is a voice x an animation style (``piper-joe__expressive``). Each utterance draws its
speaking rate (duration stretch), pitch shift and pitch range from the voice's ranges, and for
Piper also ``noise_scale`` and ``noise_w_scale``: one voice gives many prosodies.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

from .engines import Job


@dataclass(frozen=True)
class Voice:
    name: str  # corpus voice id (file-name safe)
    engine: str  # flite | festival | espeak | piper
    voice: str  # the engine's voice name
    share: float  # relative share of the corpus hours
    natural: str  # "neural" | "diphone" | "parametric" | "formant"
    stretch: tuple[float, float] = (0.85, 1.2)
    semitones: tuple[float, float] = (-3.0, 3.0)
    pitch_range: tuple[float, float] = (0.6, 1.6)
    extra: dict = field(default_factory=dict)  # name -> (lo, hi)

    def job(self, text: str, rng: random.Random, key: str) -> Job:
        extra = {k: rng.uniform(*v) for k, v in self.extra.items()}
        return Job(text=text, voice=self.voice, stretch=rng.uniform(*self.stretch),
                   semitones=rng.uniform(*self.semitones), pitch_range=rng.uniform(*self.pitch_range),
                   extra=extra, key=key)


# Shares: the most human-sounding sources get the most hours (Piper ~35 %, the four diphone
# voices, concatenations of real recorded speech, ~30 %).
VOICES: tuple[Voice, ...] = (
    Voice("piper-joe", "piper", "en_US-joe-medium", 35.0, "neural", stretch=(0.8, 1.25),
          semitones=(-2.5, 2.5), extra={"noise_scale": (0.4, 0.9), "noise_w_scale": (0.5, 1.1)}),
    Voice("flite-kal", "flite", "kal", 6.0, "diphone"),
    Voice("flite-kal16", "flite", "kal16", 7.0, "diphone"),
    Voice("festival-kal", "festival", "kal_diphone", 8.0, "diphone"),
    Voice("festival-ked", "festival", "ked_diphone", 9.0, "diphone"),
    Voice("festival-slt-hts", "festival", "cmu_us_slt_arctic_hts", 7.0, "parametric",
          semitones=(-2.0, 2.0)),
    Voice("flite-slt", "flite", "slt", 5.0, "parametric"),
    Voice("flite-awb", "flite", "awb", 5.0, "parametric"),
    Voice("flite-rms", "flite", "rms", 5.0, "parametric", semitones=(-2.0, 2.0)),
    Voice("espeak-us-m3", "espeak", "en-us+m3", 3.0, "formant"),
    Voice("espeak-us-f2", "espeak", "en-us+f2", 3.0, "formant"),
    Voice("espeak-gb-rp-m1", "espeak", "en-gb-x-rp+m1", 2.5, "formant"),
    Voice("espeak-us-klatt3", "espeak", "en-us+klatt3", 2.5, "formant"),
    Voice("espeak-gb-scot-f3", "espeak", "en-gb-scotland+f3", 2.0, "formant"),
)
BY_NAME = {v.name: v for v in VOICES}

# Animation styles: presets of `facetalk animate --style`.
STYLES: tuple[str, ...] = ("neutral", "expressive", "subtle", "precise", "lazy", "cheerful", "stern")

# Held out of train/val/test: whole voices (a parametric, a diphone and a formant one; the only
# neural voice cannot be) and one style. festival-ked (Kurt) is the one diphone voice whose
# speaker no other voice shares (kal is in flite twice and in festival). Their utterances speak
# test sentences only (split "test_voices"), at HELD_OUT_SHARE_SCALE of their share, and so does
# Piper with the held-out style: the most natural voice on unseen sentences and an unseen style.
HELD_OUT_VOICES: tuple[str, ...] = ("flite-rms", "festival-ked", "espeak-gb-scot-f3")
HELD_OUT_STYLES: tuple[str, ...] = ("lazy",)
HELD_OUT_SHARE_SCALE = 0.4
MOST_NATURAL = "piper-joe"


def speaker(voice: str, style: str) -> str:
    return f"{voice}__{style}"


def parse_speaker(name: str) -> tuple[str, str]:
    v, s = name.split("__")
    return v, s
