"""The ARPAbet phone set used throughout the corpus, phone classes, and phone segments.

Phones are the 39 CMUdict phones without stress digits, upper case; silence is ``sil``.
A segment list is ``[(start_s, end_s, phone), ...]``, contiguous, starting at 0.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

PHONES = (
    "AA AE AH AO AW AY B CH D DH EH ER EY F G HH IH IY JH K L M N NG OW OY P R S SH T TH UH UW V "
    "W Y Z ZH"
).split()
assert len(PHONES) == 39
SIL = "sil"
SILENCES = {"sil", "sp", "pau", "h#", "_"}

VOWELS = {"AA", "AE", "AH", "AO", "AW", "AY", "EH", "ER", "EY", "IH", "IY", "OW", "OY", "UH", "UW"}
BILABIALS = {"P", "B", "M"}
LABIODENTALS = {"F", "V"}
# Vowels and glides with lip rounding (including the rounded offglides of AW, OW, OY onsets).
ROUNDED = {"UW", "UH", "OW", "AO", "OY", "AW", "W", "ER", "SH", "ZH", "CH", "JH", "R"}
ROUNDED_VOWELS = {"UW", "UH", "OW", "AO", "OY", "AW"}

_STRESS = re.compile(r"[0-9]$")


def normalise(phone: str) -> str:
    """ARPAbet phone in canonical form: stress digits stripped, upper case; silences -> ``sil``."""
    p = phone.strip()
    if p.lower() in SILENCES:
        return SIL
    p = _STRESS.sub("", p).upper()
    if p not in PHONES:
        raise ValueError(f"not an ARPAbet phone: {phone!r}")
    return p


@dataclass(frozen=True)
class Segment:
    start: float
    end: float
    phone: str

    @property
    def dur(self) -> float:
        return self.end - self.start


def merge_silences(segs: list[Segment]) -> list[Segment]:
    """Join adjacent silences and drop zero-length segments."""
    out: list[Segment] = []
    for s in segs:
        if s.end - s.start <= 1e-9:
            continue
        if out and s.phone == SIL and out[-1].phone == SIL:
            out[-1] = Segment(out[-1].start, s.end, SIL)
        else:
            out.append(s)
    return out


def tidy(segs: list[Segment], duration: float | None = None) -> list[Segment]:
    """Contiguous, sorted segments from 0 to ``duration`` (when given): gaps become silence,
    the last segment is clipped or the tail padded with silence, silences merged."""
    out: list[Segment] = []
    t = 0.0
    for s in segs:
        start, end = max(s.start, t), s.end
        if duration is not None:
            end = min(end, duration)
        if start - t > 1e-6:
            out.append(Segment(t, start, SIL))
        if end > start:
            out.append(Segment(start, end, s.phone))
            t = end
    if duration is not None and duration - t > 1e-6:
        out.append(Segment(t, duration, SIL))
    return merge_silences(out)


def scale(segs: list[Segment], factor: float) -> list[Segment]:
    """Times multiplied by ``factor`` (a tempo change by 1/factor)."""
    return [Segment(s.start * factor, s.end * factor, s.phone) for s in segs]


def to_tsv(segs: list[Segment], comment: str | None = None) -> str:
    """The animator's TSV: ``start<TAB>end<TAB>PHONE`` lines (seconds)."""
    lines = [f"# {c}" for c in (comment or "").splitlines()]
    lines += [f"{s.start:.4f}\t{s.end:.4f}\t{s.phone}" for s in segs]
    return "\n".join(lines) + "\n"


def from_tsv(text: str) -> list[Segment]:
    segs = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        a, b, p = line.split("\t")
        segs.append(Segment(float(a), float(b), normalise(p)))
    return segs


def write_tsv(path: Path, segs: list[Segment], comment: str | None = None) -> None:
    path.write_text(to_tsv(segs, comment))


def to_json(segs: list[Segment]) -> list[list]:
    return [[round(s.start, 4), round(s.end, 4), s.phone] for s in segs]


def from_json(rows: list[list]) -> list[Segment]:
    return [Segment(float(a), float(b), str(p)) for a, b, p in rows]


def phone_counts(segs: list[Segment]) -> dict[str, int]:
    counts = {p: 0 for p in PHONES}
    for s in segs:
        if s.phone in counts:
            counts[s.phone] += 1
    return counts
