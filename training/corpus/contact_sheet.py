"""A contact sheet of one corpus utterance: the default head at the middle frame of successive
phones, labelled with the phone, its time and the measured midline lip opening. Rendered with the
numpy rasteriser of ``training/assets/render_preview.py``, zoomed on the lower face.

    python -m training.corpus.contact_sheet CORPUS_DIR UTTERANCE_ID [--out docs/images/corpus_contact_sheet.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import checks, head
from .arpabet import SIL
from .layout import Corpus

if TYPE_CHECKING:
    from PIL import Image

PANEL = 256
COLS = 6


def render(prims, weights: np.ndarray, centre: np.ndarray, size: int) -> Image.Image:
    from PIL import Image

    from training.assets import render_preview as rp
    old = rp.VIEW_HEIGHT
    rp.VIEW_HEIGHT = 0.15  # the lower face
    try:
        rot = rp.camera_rotation()
        meshes = []
        for prim in prims:
            pos, nrm = rp.posed(prim, weights)
            meshes.append((rp.project((pos - centre) @ rot.T, size), nrm @ rot.T, prim["albedo"],
                           prim["triangles"]))
        img = Image.fromarray(rp.to_srgb8(rp.rasterise(meshes, size)))
    finally:
        rp.VIEW_HEIGHT = old
    return img


def pick_frames(segs, fps: float, n: int) -> list[tuple[int, str, float]]:
    """Up to ``n`` (frame, phone, time) at phone middles, every phone in order if they fit,
    else spread evenly with all bilabials kept."""
    cands = [(int(round(0.5 * (s.start + s.end) * fps)), s.phone, 0.5 * (s.start + s.end))
             for s in segs if s.phone != SIL]
    if len(cands) <= n:
        return cands
    keep = [c for c in cands if c[1] in ("P", "B", "M")][: n // 2]
    rest = [c for c in cands if c not in keep]
    idx = np.linspace(0, len(rest) - 1, n - len(keep)).round().astype(int)
    return sorted(keep + [rest[i] for i in idx])


def sheet(corpus: Path, uid: str, out: Path, n: int = 18) -> Path:
    from PIL import Image, ImageDraw, ImageFont

    from training.assets import render_preview as rp
    c = Corpus(corpus)
    u = c[uid]
    prims, names = rp.load_head(head.DEFAULT_GLB)
    h = head.load()
    regions = checks.load_regions(head.DEFAULT_REGIONS)
    centre = h.base[regions["lips"]].mean(0) + np.array([0.0, 0.0, 0.0])
    motion = u["motion"]
    frames = pick_frames(u["segments"], u["fps"], n)
    opening = checks.lip_opening(h.vertices(motion[[f for f, _, _ in frames]]), regions)
    rows = (len(frames) + COLS - 1) // COLS
    title_h = 34
    img = Image.new("RGB", (COLS * PANEL, rows * PANEL + title_h), (250, 250, 250))
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default(size=16)
    draw.text((8, 8), f"{uid}: \"{u['text']}\" ({u['voice']}, style {u['style']})",
              fill=(20, 20, 20), font=font)
    for k, ((f, phone, t), op) in enumerate(zip(frames, opening)):
        p = render(prims, motion[min(f, len(motion) - 1)].astype(np.float64), centre, 2 * PANEL)
        p = p.resize((PANEL, PANEL), Image.Resampling.BOX)
        d = ImageDraw.Draw(p)
        d.text((8, 6), f"{phone}  {t:.2f} s", fill=(10, 10, 10), font=font)
        d.text((8, PANEL - 24), f"lips {op * 1000:.1f} mm", fill=(10, 10, 10), font=font)
        img.paste(p, ((k % COLS) * PANEL, title_h + (k // COLS) * PANEL))
    out.parent.mkdir(parents=True, exist_ok=True)
    img.save(out, optimize=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corpus", type=Path)
    ap.add_argument("uid")
    ap.add_argument("--out", type=Path, default=head.REPO / "docs/images/corpus_contact_sheet.png")
    ap.add_argument("--frames", type=int, default=18)
    a = ap.parse_args()
    print(f"wrote {sheet(a.corpus, a.uid, a.out, a.frames)}")


if __name__ == "__main__":
    main()
