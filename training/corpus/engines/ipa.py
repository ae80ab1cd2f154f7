"""IPA (as espeak-ng writes it, and so as Piper's phonemizer writes it) to ARPAbet.

``tokenise`` splits an IPA string into units by longest match against ``UNITS``; each unit maps
to one or more ARPAbet phones. Stress marks, length marks and combining diacritics are not units:
callers fold them into a neighbouring phone (``MARKS``).
"""

from __future__ import annotations

import unicodedata

from ..arpabet import SIL, VOWELS

# IPA unit -> ARPAbet phones. Longest match first, so diphthongs and affricates win.
UNITS: dict[str, tuple[str, ...]] = {
    # vowels and diphthongs
    "aɪə": ("AY", "AH"), "aʊə": ("AW", "AH"), "aɪɚ": ("AY", "ER"), "aʊɚ": ("AW", "ER"),
    "ɑː": ("AA",), "ɑ": ("AA",), "ɒː": ("AA",), "ɒ": ("AA",), "ɑ̃": ("AA",),
    "æ": ("AE",), "a": ("AE",), "aː": ("AA",),
    "ʌ": ("AH",), "ə": ("AH",), "ɐ": ("AH",), "əl": ("AH", "L"),
    "ɔː": ("AO",), "ɔ": ("AO",), "ɔ̃": ("AO",),
    "aʊ": ("AW",), "aɪ": ("AY",), "ɑɪ": ("AY",), "ʌɪ": ("AY",),
    "ɛ": ("EH",), "e": ("EH",), "ɛː": ("EH",), "eː": ("EH",),
    "eə": ("EH", "AH"), "ɛə": ("EH", "AH"), "ɛɹ": ("EH", "R"), "eɹ": ("EH", "R"),
    "eɪ": ("EY",), "ɛɪ": ("EY",),
    "ɚ": ("ER",), "ɝ": ("ER",), "ɜː": ("ER",), "ɜ": ("ER",), "ɜːɹ": ("ER",), "ɝː": ("ER",),
    "ɪ": ("IH",), "ᵻ": ("IH",), "ɨ": ("IH",), "ɪə": ("IH", "AH"), "ɪɹ": ("IH", "R"),
    "i": ("IY",), "iː": ("IY",), "iə": ("IY", "AH"),
    "oʊ": ("OW",), "əʊ": ("OW",), "o": ("OW",), "oː": ("OW",), "ɔʊ": ("OW",),
    "ɔɪ": ("OY",), "oɪ": ("OY",),
    "ʊ": ("UH",), "ʊə": ("UH", "AH"), "ʊɹ": ("UH", "R"),
    "uː": ("UW",), "u": ("UW",), "ʉː": ("UW",), "ʉ": ("UW",), "ɯ": ("UW",),
    # consonants
    "b": ("B",), "d": ("D",), "f": ("F",), "ɡ": ("G",), "g": ("G",), "h": ("HH",), "ɦ": ("HH",),
    "k": ("K",), "l": ("L",), "ɫ": ("L",), "ɬ": ("L",), "m": ("M",), "n": ("N",), "ŋ": ("NG",),
    "p": ("P",), "ɹ": ("R",), "r": ("R",), "ɾ": ("D",), "s": ("S",), "ʃ": ("SH",),
    "t": ("T",), "ʔ": ("T",), "θ": ("TH",), "ð": ("DH",), "v": ("V",), "w": ("W",), "ʍ": ("W",),
    "j": ("Y",), "z": ("Z",), "ʒ": ("ZH",), "tʃ": ("CH",), "dʒ": ("JH",), "x": ("K",),
    "ç": ("HH",), "ɲ": ("N",), "ɣ": ("G",), "β": ("B",), "ɸ": ("F",), "c": ("K",), "q": ("K",),
}
MAX_UNIT = max(len(u) for u in UNITS)

STRESS = {"ˈ", "ˌ"}
LENGTH = {"ː", "ˑ"}
PAUSES = {",", ".", "!", "?", ";", ":", "—", "…", "(", ")", '"', "-", "_"}
WORD_BOUNDARY = " "


def strip_diacritics(s: str) -> str:
    """Drop combining marks (syllabic, nasal, unreleased...) and tie bars."""
    return "".join(c for c in unicodedata.normalize("NFD", s)
                   if not unicodedata.combining(c) and c not in "\u0361\u035c")


def tokenise(ipa: str) -> list[tuple[str, tuple[str, ...]]]:
    """Longest-match IPA units of ``ipa`` (marks and unknown symbols skipped) with their phones."""
    s = strip_diacritics(ipa)
    out = []
    i = 0
    while i < len(s):
        for n in range(min(MAX_UNIT, len(s) - i), 0, -1):
            u = s[i:i + n]
            if u in UNITS:
                out.append((u, UNITS[u]))
                i += n
                break
        else:
            i += 1  # a mark or an unknown symbol
    return out


def unit_phones(ipa: str) -> tuple[str, ...]:
    """ARPAbet phones of one IPA phone string (may be empty, e.g. for a mark)."""
    return tuple(p for _, ph in tokenise(ipa) for p in ph)


def split_duration(start: float, end: float, phones: tuple[str, ...]) -> list[tuple[float, float, str]]:
    """Share [start, end) among ``phones``, vowels counting twice as much as consonants."""
    if len(phones) == 1:
        return [(start, end, phones[0])]
    weights = [2.0 if p in VOWELS else 1.0 for p in phones]
    total = sum(weights)
    out, t = [], start
    for p, w in zip(phones, weights):
        d = (end - start) * w / total
        out.append((t, t + d, p))
        t += d
    out[-1] = (out[-1][0], end, out[-1][2])
    return out


__all__ = ["UNITS", "STRESS", "LENGTH", "PAUSES", "WORD_BOUNDARY", "SIL", "tokenise", "unit_phones",
           "split_duration", "strip_diacritics"]
