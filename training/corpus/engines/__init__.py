"""Speech synthesisers, one module per engine. Each engine's ``synthesize(jobs, workdir)`` turns
a batch of :class:`Job` into :class:`Result` (16 kHz mono float32 audio + engine-exact ARPAbet
phone segments). Its timing parser is a separate pure function, tested on captured output."""

from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

from ..arpabet import Segment


@dataclass
class Job:
    text: str
    voice: str  # the engine's own voice name
    stretch: float = 1.0  # duration multiplier (> 1 slower)
    semitones: float = 0.0  # pitch relative to the voice's default
    pitch_range: float = 1.0  # intonation range multiplier
    extra: dict = field(default_factory=dict)  # engine-specific (Piper noise scales...)
    key: str = ""  # a file-name-safe id, used for temporary files
    seed: int = 0  # the engine's own randomness (Piper's VITS noise)


@dataclass
class Result:
    audio: np.ndarray  # float32 in [-1, 1], 16 kHz mono
    segments: list[Segment]
    raw: str  # the engine's own timing output (phones in its own phone set)


class EngineMissing(RuntimeError):
    """The engine's program or package is not installed."""


def get(engine: str):
    """The engine module by name: flite, festival, espeak, piper."""
    if engine == "flite":
        from . import flite as m
    elif engine == "festival":
        from . import festival as m
    elif engine == "espeak":
        from . import espeak as m
    elif engine == "piper":
        from . import piper as m
    else:
        raise KeyError(engine)
    return m


def available(engine: str) -> bool:
    try:
        return get(engine).available()
    except Exception:  # noqa: BLE001 - an import failure means unavailable
        return False


__all__ = ["Job", "Result", "EngineMissing", "get", "available"]
