"""The default head as a linear morph model: vertices = base + weights @ deltas, in numpy.

Read from ``assets/face/default_head.glb`` with the GLB reader of
``training/assets/render_preview.py`` (sparse accessors included). The primitives are
concatenated in the GLB's order (skin, eyes, teeth, tongue), which is the indexing of
``assets/face/regions.json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
DEFAULT_GLB = REPO / "assets/face/default_head.glb"
DEFAULT_REGIONS = REPO / "assets/face/regions.json"


@dataclass
class Head:
    names: list[str]  # the 52 ARKit target names, in the GLB's order
    base: np.ndarray  # (V, 3) float64 neutral positions
    deltas: np.ndarray  # (52, V * 3) float64 position offsets
    prim_sizes: list[int]

    @property
    def n_vertices(self) -> int:
        return len(self.base)

    def vertices(self, weights: np.ndarray, dtype=np.float32) -> np.ndarray:
        """(T, 52) weights in the GLB's target order -> (T, V * 3) positions."""
        w = np.asarray(weights, dtype=np.float64)
        return (self.base.reshape(1, -1) + w @ self.deltas).astype(dtype)

    def template(self, dtype=np.float32) -> np.ndarray:
        return self.base.astype(dtype)


@lru_cache(maxsize=2)
def load(glb: Path = DEFAULT_GLB) -> Head:
    glb = Path(glb)
    if not glb.exists():
        raise FileNotFoundError(f"{glb} not found: the default head is built by "
                                "training/assets/make_default_head.py")
    from training.assets.render_preview import load_head  # the project's GLB reader
    prims, names = load_head(glb)
    base = np.concatenate([p["positions"] for p in prims])
    deltas = np.concatenate([np.stack(p["d_pos"]) for p in prims], axis=1)  # (52, V, 3)
    return Head(list(names), base, deltas.reshape(len(names), -1), [len(p["positions"]) for p in prims])
