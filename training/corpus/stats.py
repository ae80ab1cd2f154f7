"""Corpus statistics from the manifest: hours, sentences, voices, styles, speakers, phone
coverage (all 39 ARPAbet phones, from the engines' own timings), timing agreement per engine,
bilabial contact, augmentation."""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from .arpabet import PHONES
from .checks import ONSET_TOLERANCE


def compute(rows: list[dict]) -> dict:
    secs = sum(r["duration_s"] for r in rows)
    phones: Counter = Counter()
    for r in rows:
        phones.update(p for _, _, p in r["phones"] if p in PHONES)
    by = lambda key: {k: round(v / 3600, 4) for k, v in sorted(  # noqa: E731
        _sum(rows, key).items(), key=lambda kv: -kv[1])}
    onsets: dict[str, list[float]] = defaultdict(list)
    n_onsets: Counter = Counter()
    for r in rows:
        o = r.get("onsets") or {}
        onsets[r["engine"]] += o.get("errors_ms", [])
        n_onsets[r["engine"]] += o.get("n", 0)
    onset_stats = {}
    for eng, errs in sorted(onsets.items()):
        e = np.abs(np.array(errs))
        onset_stats[eng] = {
            "onsets": n_onsets[eng], "clear": len(e),
            "median_abs_ms": round(float(np.median(e)), 2) if len(e) else None,
            "within_30ms": round(float((e <= ONSET_TOLERANCE * 1000).mean()), 4) if len(e) else None,
        }
    bil = Counter()
    for r in rows:
        c = r.get("checks") or {}
        bil["bilabials"] += c.get("bilabials", 0)
        bil["missed"] += c.get("bilabials_missed", 0)
        bil["weights_bad"] += int(not c.get("weights_ok", True))
    aug = Counter(s["type"] for r in rows for s in r["augmentation"])
    aug["clean"] = sum(not r["augmentation"] for r in rows)
    return {
        "hours": round(secs / 3600, 4),
        "utterances": len(rows),
        "sentences": len({r["sentence_id"] for r in rows}),
        "voices": len({r["voice"] for r in rows}),
        "styles": len({r["style"] for r in rows}),
        "speakers": len({r["speaker"] for r in rows}),
        "hours_by_voice": by("voice"),
        "hours_by_kind": by("voice_kind"),
        "hours_by_style": by("style"),
        "hours_by_split": by("split"),
        "sentences_by_split": {s: len({r["sentence_id"] for r in rows if r["split"] == s})
                               for s in ("train", "val", "test", "test_voices")},
        "phone_counts": {p: phones[p] for p in PHONES},
        "phones_covered": sum(phones[p] > 0 for p in PHONES),
        "onsets_by_engine": onset_stats,
        "bilabial_contact": dict(bil),
        "augmentation": dict(aug),
    }


def _sum(rows: list[dict], key: str) -> Counter:
    c: Counter = Counter()
    for r in rows:
        c[r[key]] += r["duration_s"]
    return c


def format_stats(s: dict) -> str:
    lines = [
        f"hours {s['hours']:.3f}  utterances {s['utterances']}  sentences {s['sentences']}  "
        f"voices {s['voices']}  styles {s['styles']}  speakers {s['speakers']}",
        "hours by split: " + ", ".join(f"{k} {v:.3f}" for k, v in s["hours_by_split"].items()),
        "sentences by split: " + ", ".join(f"{k} {v}" for k, v in s["sentences_by_split"].items()),
        "hours by kind: " + ", ".join(f"{k} {v:.3f}" for k, v in s["hours_by_kind"].items()),
        "hours by voice: " + ", ".join(f"{k} {v:.3f}" for k, v in s["hours_by_voice"].items()),
        f"phones covered: {s['phones_covered']}/39  "
        + " ".join(f"{p}:{n}" for p, n in s["phone_counts"].items()),
        "voicing onsets vs phone boundaries (clean audio): " + "; ".join(
            f"{e} median {o['median_abs_ms']} ms, {100 * (o['within_30ms'] or 0):.1f}% within 30 ms "
            f"({o['clear']} onsets)" for e, o in s["onsets_by_engine"].items()),
        f"bilabial contact: {s['bilabial_contact']}",
        "augmentation: " + ", ".join(f"{k} {v}" for k, v in sorted(s["augmentation"].items())),
    ]
    return "\n".join(lines)


def main() -> None:
    import argparse

    from .layout import read_manifest
    ap = argparse.ArgumentParser(description="Print the statistics of a built corpus.")
    ap.add_argument("corpus", type=Path)
    a = ap.parse_args()
    s = compute(read_manifest(a.corpus))
    print(format_stats(s))
    (a.corpus / "stats.json").write_text(json.dumps(s, indent=1) + "\n")


if __name__ == "__main__":
    main()
