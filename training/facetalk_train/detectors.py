"""Frame detectors: two logistic units on the stage-2 model's audio features (``encode_audio``, one
frame, so no look-ahead or context beyond what the adapter already has) that floor the output.

- **seal**: P(the lips are sealed at this frame), trained on the corpus's seal fraction
  (``arkit.encode_seal`` ≥ 0.5); the output's seal fraction becomes
  ``max(s, ramp(p, from, to))``, where ``ramp(p, a, b) = clip((p − a)/(b − a), 0, 1)``.
- **open**: P(this frame is in an open vowel, AA AE AH AO AW AY), trained on the corpus's phone
  timings; jawOpen becomes ``max(jawOpen, jaw_open·ramp(p, from, to))``.

Why: the autoregressive decoder chooses whole mouth shapes from the codebook and, on real voices,
often misses a bilabial that a linear unit on the same features hears, and opens short vowels
less than they are spoken. The floors act on the output only (in data units, before the seal
fraction becomes ``mouthClose``); what the decoder feeds back to itself is unchanged. The Rust
runtime does the same (``crates/infer/src/models/two_stage/detectors.rs``). The units are fitted
by ``fit_detectors``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arkit import ARKIT_NAMES


@dataclass
class Ramp:
    """``clip((p − from)/(to − from), 0, 1)``, scaled by ``jaw_open`` for the open floor."""

    start: float
    end: float
    jaw_open: float = 1.0

    def __post_init__(self):
        if not (0.0 <= self.start < self.end <= 1.0 and 0.0 <= self.jaw_open <= 1.0):
            raise ValueError(f"a detector ramp needs 0 <= from < to <= 1 and jaw_open in [0, 1], got from "
                             f"{self.start}, to {self.end}, jaw_open {self.jaw_open}")

    def __call__(self, p):
        return self.jaw_open * ((p - self.start) / (self.end - self.start)).clip(0.0, 1.0)

    def to_dict(self, with_jaw: bool) -> dict:
        d = {"from": self.start, "to": self.end}
        if with_jaw:
            d["jaw_open"] = self.jaw_open
        return d


@dataclass
class DetectorsConfig:
    """The ``architecture.detectors`` entry: either floor may be absent (the unit is still there)."""

    seal: Ramp | None = None
    open: Ramp | None = None

    @classmethod
    def from_dict(cls, d: dict) -> "DetectorsConfig":
        seal, opn = d.get("seal"), d.get("open")
        return cls(Ramp(seal["from"], seal["to"]) if seal else None,
                   Ramp(opn["from"], opn["to"], opn["jaw_open"]) if opn else None)

    def to_dict(self) -> dict:
        return {"seal": self.seal.to_dict(False) if self.seal else None,
                "open": self.open.to_dict(True) if self.open else None}


def apply(motion: np.ndarray, probs: np.ndarray, cfg: dict, names=ARKIT_NAMES) -> np.ndarray:
    """The floors of ``cfg`` (``architecture.detectors``) on ``motion [T, 52]`` in data units with a
    seal fraction in the mouthClose column; ``probs [T, 2]``. Returns a copy."""
    d = DetectorsConfig.from_dict(cfg)
    out = motion.copy()
    close, jaw = names.index("mouthClose"), names.index("jawOpen")
    if d.seal:
        out[:, close] = np.maximum(out[:, close], d.seal(probs[:, 0]))
    if d.open:
        out[:, jaw] = np.maximum(out[:, jaw], d.open(probs[:, 1]))
    return out
