"""Festival / flite US English phone set (``radio`` / cmu) to ARPAbet."""

from __future__ import annotations

from ..arpabet import PHONES, SIL

# Phones of the festvox US sets that are not plain ARPAbet.
EXTRA: dict[str, tuple[str, ...]] = {
    "ax": ("AH",), "axr": ("ER",), "ix": ("IH",), "ux": ("UW",), "dx": ("D",), "nx": ("N",),
    "el": ("L",), "em": ("M",), "en": ("N",), "hv": ("HH",), "q": ("T",),
    "pau": (), "h#": (), "brth": (), "sil": (), "#": (),
}


def to_arpabet(phone: str) -> tuple[str, ...]:
    """ARPAbet phones for one festvox phone; ``()`` for silence. Raises on an unknown phone."""
    p = phone.strip().lower()
    if p in EXTRA:
        return EXTRA[p]
    u = p.rstrip("012").upper()
    if u in PHONES:
        return (u,)
    raise ValueError(f"unknown festvox phone {phone!r}")


def segments_from_ends(pairs: list[tuple[str, float]]):
    """(phone, end time) pairs, as flite -psdur and festival's Segment relation give them,
    -> ARPAbet :class:`Segment` list (silences as ``sil``)."""
    from ..arpabet import Segment, merge_silences
    out, t = [], 0.0
    for phone, end in pairs:
        mapped = to_arpabet(phone)
        if end < t:  # festival can report a segment ending before its predecessor; keep order
            end = t
        if not mapped:
            out.append(Segment(t, end, SIL))
        elif len(mapped) == 1:
            out.append(Segment(t, end, mapped[0]))
        else:
            from .ipa import split_duration
            out += [Segment(a, b, p) for a, b, p in split_duration(t, end, mapped)]
        t = end
    return merge_silences(out)
