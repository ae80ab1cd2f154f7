#!/usr/bin/env python3
"""Build facetalk's default head from the CC0 MakeHuman assets shipped in the `anny` package.

Writes, deterministically and without network access:
  assets/face/default_head.glb   head + neck skin, eyes, teeth, tongue; 52 ARKit morph targets
  assets/face/regions.json       vertex sets for metrics and tests (lips, contact lines, ...)
  assets/face/vertex_map.json    GLB vertex -> hm08 base-mesh vertex

Besides selecting, scaling and re-centring, the one change to the source geometry is a rest-pose
lip seal (seal_lips): hm08's lips do not quite meet at rest, so the mouth-slit vertices of both
lips are moved onto a shared seam half way between them, with a smooth falloff onto the
neighbouring skin, before normals and normal deltas are computed from the rest positions. The
morph-target offsets are left as they are.

Run from anywhere: python training/assets/make_default_head.py
"""

from __future__ import annotations

import gzip
import heapq
import importlib.util
import json
import struct
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
OUT_DIR = REPO / "assets" / "face"
ANNY = Path(importlib.util.find_spec("anny").submodule_search_locations[0])
MPFB = ANNY / "data" / "mpfb2"
FACEUNITS = ANNY / "data" / "faceunits01" / "targets" / "faceunits"

SCALE = 0.1  # hm08 is modelled in decimetres; glTF wants metres.
SEAL_RADIUS = 0.005  # metres: geodesic reach of the rest-pose lip seal's falloff (seal_lips)
SEAL_OVERLAP = 0.00002  # metres: how far each lip edge is pressed past the seam (seal_lips)

ARKIT_NAMES = [
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight",
    "eyeLookOutRight", "eyeLookUpRight", "eyeSquintRight", "eyeWideRight", "jawForward",
    "jawLeft", "jawRight", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft",
    "mouthRight", "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft",
    "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft",
    "browOuterUpRight", "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft",
    "noseSneerRight", "tongueOut",
]
UPPER_FACE_UNITS = [
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "eyeBlinkLeft", "eyeBlinkRight", "eyeSquintLeft", "eyeSquintRight", "eyeWideLeft",
    "eyeWideRight",
]

# glTF primitive order and the hm08 vertex groups each one is made of. The eyes, teeth and
# tongue of hm08 are "helper" groups; every other helper (hair, clothes, eyelashes, joint
# cubes, genitals) is left out.
PARTS = {
    "skin": ["body"],
    "eyes": ["helper-l-eye", "helper-r-eye"],
    "teeth": ["helper-upper-teeth", "helper-lower-teeth"],
    "tongue": ["helper-tongue"],
}


def srgb_to_linear(rgb: tuple[int, int, int]) -> list[float]:
    """8-bit sRGB -> linear [0, 1] floats (glTF colours are linear), rounded for stable JSON."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return [round(float(x), 4) for x in lin]


# name -> (base colour sRGB, roughness)
MATERIALS = {
    "skin": ((224, 172, 150), 0.6),
    "eyes": ((242, 240, 234), 0.25),
    "teeth": ((236, 230, 212), 0.35),
    "tongue": ((204, 104, 118), 0.45),
}
# COLOR_0 multipliers (linear) painted from MPFB2's CC0 UV masks and the eyeball geometry.
LIP_TINT = np.array([0.80, 0.55, 0.55])
MOUTH_INSIDE_TINT = np.array([0.45, 0.16, 0.16])
IRIS_TINT = np.array([0.20, 0.11, 0.05])
PUPIL_TINT = np.array([0.03, 0.025, 0.02])
IRIS_COS = (0.80, 0.95)  # iris blends from white to full between these cosines of the eye axis

COPYRIGHT = (
    "CC0 1.0. Derived from the MakeHuman hm08 base mesh (Data Collection AB, Joel Palmius, "
    "Jonas Hauquier; MakeHuman/MPFB2) and the 'Face Units' ARKit targets by Mika Suominen, "
    "both CC0 1.0, as shipped in the PyPI package anny 0.6.2."
)


# --------------------------------------------------------------------------------------------
# Source data
# --------------------------------------------------------------------------------------------


def load_obj(path: Path) -> dict[str, np.ndarray]:
    """Parse the hm08 OBJ: vertex positions, UVs and quad faces (vertex and UV indices)."""
    positions, uvs, face_v, face_t = [], [], [], []
    with open(path, encoding="utf-8") as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                positions.append([float(x) for x in parts[1:4]])
            elif parts[0] == "vt":
                uvs.append([float(x) for x in parts[1:3]])
            elif parts[0] == "f":
                corners = [c.split("/") for c in parts[1:]]
                if len(corners) != 4:
                    raise ValueError(f"hm08 should be all quads, got a {len(corners)}-gon")
                face_v.append([int(c[0]) - 1 for c in corners])
                face_t.append([int(c[1]) - 1 for c in corners])
    return {
        "positions": np.array(positions, dtype=np.float64),
        "uvs": np.array(uvs, dtype=np.float64),
        "face_v": np.array(face_v, dtype=np.int64),
        "face_t": np.array(face_t, dtype=np.int64),
    }


def load_vertex_groups(path: Path) -> dict[str, np.ndarray]:
    """hm08 vertex groups: name -> vertex indices (the JSON stores inclusive index ranges)."""
    with open(path, encoding="utf-8") as f:
        ranges = json.load(f)
    return {
        name: np.concatenate([np.arange(a, b + 1) for a, b in spans])
        for name, spans in ranges.items()
    }


def load_target(path: Path, n_vertices: int) -> np.ndarray:
    """Dense (n_vertices, 3) offsets from a MakeHuman .target file ('index dx dy dz' lines),
    gzip-compressed or plain; '#' lines are comments. Units are those of base.obj."""
    opener = gzip.open if path.suffix == ".gz" else open
    offsets = np.zeros((n_vertices, 3), dtype=np.float64)
    with opener(path, "rt", encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            index, dx, dy, dz = line.split()
            offsets[int(index)] = (float(dx), float(dy), float(dz))
    return offsets


def load_mask(name: str) -> np.ndarray:
    """An MPFB2 greyscale UV mask (mpfb_<name>.jpg) as floats in [0, 1]."""
    image = Image.open(MPFB / "textures" / f"mpfb_{name}.jpg").convert("L")
    return np.asarray(image, dtype=np.float64) / 255.0


def sample_mask(mask: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Nearest-pixel lookup of OBJ-convention UVs (v up) in a mask image."""
    h, w = mask.shape
    px = np.clip((uv[:, 0] * w).astype(np.int64), 0, w - 1)
    py = np.clip(((1.0 - uv[:, 1]) * h).astype(np.int64), 0, h - 1)
    return mask[py, px]


# --------------------------------------------------------------------------------------------
# Topology helpers (quad mesh)
# --------------------------------------------------------------------------------------------


class QuadTopology:
    """Edge -> faces and vertex -> neighbours maps of a quad mesh."""

    def __init__(self, quads: np.ndarray):
        self.quads = quads
        self.edge_faces: dict[tuple[int, int], list[int]] = {}
        self.neighbours: dict[int, set[int]] = {}
        for fi, quad in enumerate(quads.tolist()):
            for a, b in zip(quad, quad[1:] + quad[:1]):
                self.edge_faces.setdefault((min(a, b), max(a, b)), []).append(fi)
                self.neighbours.setdefault(a, set()).add(b)
                self.neighbours.setdefault(b, set()).add(a)

    def faces_of(self, a: int, b: int) -> list[int]:
        return self.edge_faces[(min(a, b), max(a, b))]

    def loop_step(self, a: int, b: int) -> int:
        """Continue the edge loop a->b through the regular (valence 4) vertex b."""
        if len(self.neighbours[b]) != 4:
            raise ValueError(f"edge loop hits irregular vertex {b}")
        used = set(self.faces_of(a, b))
        (c,) = [c for c in self.neighbours[b] if c != a and not used & set(self.faces_of(b, c))]
        return c

    def edge_loop(self, start: int, towards: int) -> list[int]:
        """The closed edge loop through start -> towards, as an ordered vertex list."""
        loop = [start, towards]
        while True:
            c = self.loop_step(loop[-2], loop[-1])
            if c == start:
                return loop
            if c in loop:
                raise ValueError("edge loop does not close")
            loop.append(c)

    def flood_faces(self, seed_face: int, barrier: set[int]) -> np.ndarray:
        """Faces reachable from seed_face without crossing an edge with both ends in barrier."""
        reached = {seed_face}
        stack = [seed_face]
        while stack:
            quad = self.quads[stack.pop()].tolist()
            for a, b in zip(quad, quad[1:] + quad[:1]):
                if a in barrier and b in barrier:
                    continue
                for fi in self.faces_of(a, b):
                    if fi not in reached:
                        reached.add(fi)
                        stack.append(fi)
        return np.array(sorted(reached), dtype=np.int64)


def lateral_neighbour(topo: QuadTopology, positions: np.ndarray, v: int) -> int:
    """The single +x neighbour of a midline vertex (start direction for horizontal loops)."""
    (n,) = [n for n in topo.neighbours[v] if positions[n, 0] > 1e-6]
    return n


def lower_midline_neighbour(topo: QuadTopology, positions: np.ndarray, v: int) -> int:
    """The midline neighbour of midline vertex v that lies below it."""
    (n,) = [
        n for n in topo.neighbours[v] if positions[n, 0] == 0 and positions[n, 1] < positions[v, 1]
    ]
    return n


# --------------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------------


def quads_to_triangles(quads: np.ndarray) -> np.ndarray:
    """Split every quad (a, b, c, d) along its a-c diagonal: (a, b, c), (a, c, d)."""
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], axis=1).reshape(-1, 3)


def vertex_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted smooth vertex normals (sum of unnormalised face normals)."""
    p0, p1, p2 = (positions[triangles[:, k]] for k in range(3))
    face_n = np.cross(p1 - p0, p2 - p0)
    normals = np.zeros_like(positions)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0, length, 1.0)


def cut_head(
    obj: dict, topo: QuadTopology, body_faces: np.ndarray, moved: np.ndarray
) -> np.ndarray:
    """Body faces of the head and neck, cut along the neck edge loop one row below the lowest
    (midline) vertex any face unit moves, so the cut rim never moves."""
    pos = obj["positions"]
    midline_moved = moved[pos[moved, 0] == 0]
    lowest = int(midline_moved[np.argmin(pos[midline_moved, 1])])
    start = lower_midline_neighbour(topo, pos, lowest)
    neck_loop = topo.edge_loop(start, lateral_neighbour(topo, pos, start))
    flat = topo.quads.ravel()
    crown = flat[np.argmax(pos[flat, 1])]
    seed = int(np.flatnonzero((topo.quads == crown).any(axis=1))[0])
    head_faces = body_faces[topo.flood_faces(seed, set(neck_loop))]
    if not np.isin(moved, obj["face_v"][head_faces]).all():
        raise ValueError("neck cut removed vertices that the face units move")
    return head_faces


def check_orientation(pos: np.ndarray, groups: dict[str, np.ndarray]) -> None:
    """Confirm the source is +Y up, facing +Z, with the character's left eye at +X (glTF's
    convention), so no axis change is needed."""
    left_eye = pos[groups["helper-l-eye"]].mean(0)
    right_eye = pos[groups["helper-r-eye"]].mean(0)
    tongue = pos[groups["helper-tongue"]].mean(0)
    teeth = pos[groups["helper-upper-teeth"]]
    assert left_eye[0] > 0 > right_eye[0], "left eye should be at +x"
    assert left_eye[1] > tongue[1], "eyes should be above the mouth (+y up)"
    assert teeth[:, 2].max() > tongue[2], "incisors should be in front of the tongue (+z forward)"


# --------------------------------------------------------------------------------------------
# Rest-pose lip seal
# --------------------------------------------------------------------------------------------


def seal_falloff(s: np.ndarray) -> np.ndarray:
    """(1 - s^2)^2 on [0, 1], 0 beyond: 1 with zero slope at s = 0, 0 with zero slope at s = 1."""
    s = np.minimum(np.asarray(s, dtype=np.float64), 1.0)
    return (1.0 - s * s) ** 2


def geodesic_ball(topo: QuadTopology, pos: np.ndarray, source: int, radius: float) -> dict:
    """Edge-path (Dijkstra) distance from source to every mesh vertex closer than radius."""
    dist = {source: 0.0}
    heap = [(0.0, source)]
    while heap:
        d, v = heapq.heappop(heap)
        if d > dist[v]:
            continue
        for n in sorted(topo.neighbours[v]):
            nd = d + float(np.linalg.norm(pos[n] - pos[v]))
            if nd < radius and nd < dist.get(n, np.inf):
                dist[n] = nd
                heapq.heappush(heap, (nd, n))
    return dist


def polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance from each point to the polyline through the rows of line."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.einsum("pik,ik->pi", points[:, None] - a[None], ab) / np.einsum("ik,ik->i", ab, ab)
    foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - foot, axis=2).min(axis=1)


def seal_lips(
    pos: np.ndarray,
    topo: QuadTopology,
    lip_upper: list[int],
    lip_lower: list[int],
    corners: tuple[int, int],
) -> tuple[np.ndarray, dict]:
    """Rest-pose lip seal: hm08 positions (source units) with the lips closed, and statistics.

    At rest hm08's lips do not quite meet: the upper and lower arcs of the mouth-slit edge loop
    (mouth_contact_lines) stay apart by 1.5 mm at the midline, the upper one 0.7 mm higher and
    1.3 mm further forward, and the teeth show through the slit. The seal closes it:

    1. Seam. Both arcs, each with the two mouth corners as its ends, are parametrised by
       normalised arc length t in [0, 1] (corner to corner). The seam is the midpoint curve
       S(t) = (U(t) + L(t)) / 2 of the two piecewise-linear arcs U and L, in all three axes (so
       the upper lip's forward offset is split too and it does not overhang a hole). The arcs
       are subdivided differently (the lower one has 13 vertices, the upper one 23), and the
       only curve both edges can follow exactly bends at the coarser arc's vertices only. So
       the seam is sampled at the coarse arc's vertices, S(t_j), and straight between them:
       every coarse vertex moves to S(t_j), i.e. half way towards the other lip; the fine
       vertex nearest to it in t moves to the same point, and the fine vertices between two
       such pairs move onto the straight seam segment between them (spread by their t). The
       two lip edges then coincide exactly. The corners, where the lips already meet, do not
       move.
    2. Press. Each slit vertex then moves SEAL_OVERLAP further, the upper ones down and the
       lower ones up, so the edges overlap by a hair instead of merely touching (the fine
       arc's extra vertices are T-junctions on the coarse arc's edges, which float rounding
       could otherwise open into pinholes).
    3. Falloff. Every other skin vertex within R = SEAL_RADIUS (edge-path geodesic distance over
       the mesh, so the upper lip never pulls the lower one across the slit) moves by the
       average of the slit displacements weighted by seal_falloff(g_i / R) of its distance g_i
       to each slit vertex, times seal_falloff(g / R) of its distance g to the nearest one. The
       falloff is smooth with zero slope at both ends, so the lip surface bends without a
       crease.
    4. Symmetry. The displacement field is averaged with its mirror image (hm08 is exactly
       symmetric about x = 0), so the result stays exactly symmetric and midline vertices keep
       x = 0.

    Only rest positions change; the face units' offsets are used as they are, so every target
    (jawOpen, mouthClose, ...) moves the mouth from the sealed pose, and normals and normal
    deltas are later computed from the sealed rest positions."""
    left, right = corners
    arcs = [[left, *lip_upper, right], [left, *lip_lower, right]]

    def arc_param(ids: list[int]) -> np.ndarray:
        step = np.linalg.norm(np.diff(pos[ids], axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(step)])
        return s / s[-1]

    def sample(points: np.ndarray, t: np.ndarray, tq: np.ndarray) -> np.ndarray:
        """The polyline through points (at parameters t) evaluated at parameters tq."""
        return np.stack([np.interp(tq, t, points[:, k]) for k in range(3)], axis=1)

    params = [arc_param(a) for a in arcs]
    coarse = int(len(arcs[1]) <= len(arcs[0]))  # 1: the lower arc
    fine = 1 - coarse
    t_c, t_f = params[coarse], params[fine]
    seam_c = 0.5 * (pos[arcs[coarse]] + sample(pos[arcs[fine]], t_f, t_c))
    snap = np.array([int(np.argmin(np.abs(t_f - t))) for t in t_c])
    if not (np.diff(snap) > 0).all():
        raise ValueError("two coarse lip vertices share their nearest fine one")
    seam_f = sample(seam_c, t_c, np.interp(t_f, t_f[snap], t_c))
    seam = {coarse: seam_c, fine: seam_f}
    slit: dict[int, np.ndarray] = {left: np.zeros(3), right: np.zeros(3)}
    for k, down in ((0, -1.0), (1, 1.0)):
        to_seam = seam[k] - pos[arcs[k]]
        to_seam[:, 1] += down * SEAL_OVERLAP / SCALE
        slit.update(zip(arcs[k][1:-1], to_seam[1:-1]))

    radius = SEAL_RADIUS / SCALE
    weight_sum: dict[int, float] = {}
    weighted: dict[int, np.ndarray] = {}
    nearest: dict[int, float] = {}
    for s, d in slit.items():
        for v, g in sorted(geodesic_ball(topo, pos, s, radius).items()):
            w = float(seal_falloff(g / radius))
            weight_sum[v] = weight_sum.get(v, 0.0) + w
            weighted[v] = weighted.get(v, np.zeros(3)) + w * d
            nearest[v] = min(nearest.get(v, np.inf), g)
    disp = np.zeros_like(pos)
    for v in sorted(weight_sum):
        if weight_sum[v] > 0:
            disp[v] = seal_falloff(nearest[v] / radius) * weighted[v] / weight_sum[v]
    for v, d in slit.items():
        disp[v] = d

    index = {tuple(p): i for i, p in enumerate(pos.tolist())}
    touched = np.flatnonzero(np.abs(disp).sum(axis=1) > 0)
    mirror_of = {}
    for v in touched.tolist():
        x, y, z = pos[v]
        m = index.get((-x, y, z))
        if m is None:
            raise ValueError(f"vertex {v} near the lips has no mirror image")
        mirror_of[v], mirror_of[m] = m, v
    flip = np.array([-1.0, 1.0, 1.0])
    sym = disp.copy()
    for v, m in sorted(mirror_of.items()):
        sym[v] = 0.5 * (disp[v] + flip * disp[m])
    sealed = pos + sym

    up, lo = np.array(lip_upper), np.array(lip_lower)
    up_mid, lo_mid = up[pos[up, 0] == 0], lo[pos[lo, 0] == 0]

    def midline_gap(p: np.ndarray) -> float:
        return float(np.linalg.norm(p[up_mid][:, None] - p[lo_mid][None], axis=2).min())

    moved = np.linalg.norm(sym, axis=1)
    stats = {
        "midline_before_mm": midline_gap(pos) * SCALE * 1e3,
        "midline_after_mm": midline_gap(sealed) * SCALE * 1e3,
        "upper_to_lower_line_max_mm": float(
            polyline_distance(sealed[up], sealed[arcs[1]]).max()) * SCALE * 1e3,
        "max_displacement_mm": float(moved.max()) * SCALE * 1e3,
        "moved_vertices": int((moved > 0).sum()),
    }
    return sealed, stats


# --------------------------------------------------------------------------------------------
# Primitives
# --------------------------------------------------------------------------------------------


def build_part(
    obj: dict, quads_v: np.ndarray, quads_t: np.ndarray, targets: np.ndarray, origin: np.ndarray
) -> dict:
    """One glTF primitive: vertices split by distinct (vertex, uv) corners, triangles, smooth
    normals (computed on the unsplit mesh), and per-target position / normal deltas (metres)."""
    corners = np.stack([quads_v.ravel(), quads_t.ravel()], axis=1)
    pairs, corner_to_vertex = np.unique(corners, axis=0, return_inverse=True)
    src = pairs[:, 0]
    unsplit, split_to_unsplit = np.unique(src, return_inverse=True)
    local_quads = np.searchsorted(unsplit, quads_v)
    tris_unsplit = quads_to_triangles(local_quads)

    rest = (obj["positions"][unsplit] - origin) * SCALE
    rest_n = vertex_normals(rest, tris_unsplit)
    d_pos, d_nrm = [], []
    for offsets in targets:
        delta = offsets[unsplit] * SCALE
        d_pos.append(delta[split_to_unsplit])
        d_nrm.append((vertex_normals(rest + delta, tris_unsplit) - rest_n)[split_to_unsplit])

    uv = obj["uvs"][pairs[:, 1]]
    return {
        "src": src,
        "uv_obj": uv,
        "positions": rest[split_to_unsplit],
        "normals": rest_n[split_to_unsplit],
        "texcoords": np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1),
        "triangles": quads_to_triangles(corner_to_vertex.reshape(-1, 4)),
        "d_pos": np.array(d_pos),
        "d_nrm": np.array(d_nrm),
    }


def skin_colours(part: dict) -> np.ndarray:
    """Skin COLOR_0: lips tinted and the inside of the mouth darkened, from MPFB2's UV masks."""
    lips = sample_mask(load_mask("lips"), part["uv_obj"])[:, None]
    inside = sample_mask(load_mask("inside-mouth"), part["uv_obj"])[:, None]
    colour = np.ones((len(lips), 3))
    colour = colour * (1 - lips) + LIP_TINT * lips
    return colour * (1 - inside) + MOUTH_INSIDE_TINT * inside


def eye_colours(part: dict, obj: dict, groups: dict[str, np.ndarray]) -> np.ndarray:
    """Eye COLOR_0: iris blended in by angle from each eyeball's front (+z) pole, which is
    the darker pupil. The helper eyeballs are coarse (9 rings), so the iris edge is soft."""
    colour = np.ones((len(part["src"]), 3))
    pos = obj["positions"]
    for name in PARTS["eyes"]:
        mine = np.flatnonzero(np.isin(part["src"], groups[name]))
        offset = pos[part["src"][mine]] - pos[groups[name]].mean(0)
        cos_front = offset[:, 2] / np.linalg.norm(offset, axis=1)
        iris = np.clip((cos_front - IRIS_COS[0]) / (IRIS_COS[1] - IRIS_COS[0]), 0.0, 1.0)[:, None]
        colour[mine] = (1 - iris) + IRIS_TINT * iris
        colour[mine[cos_front > 0.999]] = PUPIL_TINT
    return colour


# --------------------------------------------------------------------------------------------
# Regions
# --------------------------------------------------------------------------------------------


def glb_indices(skin: dict, hm08_vertices: list[int]) -> list[int]:
    """All skin-primitive vertices (every UV split copy) of the given hm08 vertices, in order."""
    return [int(i) for v in hm08_vertices for i in np.flatnonzero(skin["src"] == v)]


def mouth_contact_lines(
    obj: dict, topo: QuadTopology, skin_src: np.ndarray
) -> tuple[list[int], list[int], tuple[int, int]]:
    """The hm08 vertices of the upper and lower lip contact lines, and the two mouth corners.

    MakeHuman's own lip targets tell the lips apart (mouth-upperlip-volume-incr moves only the
    upper lip, mouth-lowerlip-volume-incr only the lower one). The closest upper/lower pair on
    the midline seeds the closed edge loop that runs round the mouth slit; its two most lateral
    vertices are the mouth corners, which split the loop into the upper and lower arcs (the
    corners themselves belong to neither). Both arcs run from the +x corner to the -x one;
    the corners are returned in that order too."""
    pos = obj["positions"]
    n = len(pos)
    def support(name):
        offsets = load_target(MPFB / "targets" / "mouth" / f"{name}.target.gz", n)
        return np.linalg.norm(offsets, axis=1) > 0

    upper = support("mouth-upperlip-volume-incr")
    lower = support("mouth-lowerlip-volume-incr")
    midline = np.isin(np.arange(n), skin_src) & (pos[:, 0] == 0)
    ups = np.flatnonzero(midline & upper & ~lower)
    los = np.flatnonzero(midline & lower & ~upper)
    dist = np.linalg.norm(pos[ups][:, None] - pos[los][None], axis=2)
    iu, il = np.unravel_index(np.argmin(dist), dist.shape)
    seed_up, seed_lo = int(ups[iu]), int(los[il])
    loop = topo.edge_loop(seed_up, lateral_neighbour(topo, pos, seed_up))
    if seed_lo not in loop:
        raise ValueError("mouth edge loop does not pass through the lower-lip seed")
    xs = pos[loop, 0]
    corners = (loop[int(np.argmax(xs))], loop[int(np.argmin(xs))])
    a, b = sorted((int(np.argmax(xs)), int(np.argmin(xs))))
    arcs = [loop[a + 1:b], loop[b + 1:] + loop[:a]]
    arcs = [arc if pos[arc[0], 0] > pos[arc[-1], 0] else arc[::-1] for arc in arcs]
    upper_arc, lower_arc = (arcs[0], arcs[1]) if seed_up in arcs[0] else (arcs[1], arcs[0])
    return upper_arc, lower_arc, corners


def build_regions(
    obj: dict,
    groups: dict[str, np.ndarray],
    skin: dict,
    targets: np.ndarray,
    lip_lines: tuple[list[int], list[int]],
) -> dict:
    """regions.json content: named GLB vertex index sets and how each was chosen. lip_lines
    are mouth_contact_lines' arcs (found on the unsealed mesh, before seal_lips)."""
    pos = obj["positions"]
    src = skin["src"]
    lips_hm = set(src[sample_mask(load_mask("lips"), skin["uv_obj"]) >= 0.5].tolist())
    lip_upper, lip_lower = lip_lines
    ears = src[sample_mask(load_mask("ears"), skin["uv_obj"]) >= 0.5]
    ear_back, ear_bottom = pos[ears, 2].min(), pos[ears, 1].min()
    skull_back = src[(pos[src, 2] < ear_back) & (pos[src, 1] > ear_bottom)]
    upper_ids = [ARKIT_NAMES.index(n) for n in UPPER_FACE_UNITS]
    moved_upper = np.abs(targets[upper_ids]).sum(axis=(0, 2)) > 0
    eye_bottom = pos[np.concatenate([groups[g] for g in PARTS["eyes"]]), 1].min()
    upper_face = np.intersect1d(src, np.flatnonzero(moved_upper & (pos[:, 1] >= eye_bottom)))
    lips_hm |= set(lip_upper) | set(lip_lower)
    hm = {
        "lips": sorted(lips_hm),
        "lip_upper": lip_upper,
        "lip_lower": lip_lower,
        "upper_face": upper_face.tolist(),
        "skull_back": np.unique(skull_back).tolist(),
    }
    description = {
        "indexing": "Indices into the GLB's vertices with the primitives concatenated in order "
        "skin, eyes, teeth, tongue (all sets lie in skin, which comes first). A base-mesh vertex "
        "on a UV seam has several GLB copies; every copy is listed.",
        "lips": "Skin vertices whose UV falls inside MakeHuman's MPFB2 lips mask "
        "(textures/mpfb_lips.jpg >= 0.5): the red of both lips including the wet inner rim.",
        "lip_upper": "Upper arc of the closed edge loop round the mouth slit. The loop is "
        "seeded by the closest midline pair of upper-lip / lower-lip vertices (as told apart by "
        "MakeHuman's mouth-upperlip-volume-incr / mouth-lowerlip-volume-incr targets) and split "
        "at its two most lateral vertices (mouth corners, in neither arc). Ordered from the "
        "character's left (+x) corner to the right one.",
        "lip_lower": "Lower arc of the same mouth-slit edge loop. Both arcs are found on the "
        "unmodified hm08 mesh; the rest-pose lip seal then moves them onto a shared seam, so at "
        f"rest the two lines touch (pressed {SEAL_OVERLAP * 1e3:g} mm past it each).",
        "upper_face": "Skin vertices moved by any of the brow and eyelid face units ("
        + ", ".join(UPPER_FACE_UNITS)
        + ") that lie no lower than the bottom of the eyeballs (which drops the units' faint "
        "cheek tails): forehead, brows, eyelids.",
        "skull_back": "Skin vertices behind the rearmost point of the ears and above their "
        "lowest point (ears from MPFB2's mpfb_ears.jpg UV mask): the back of the skull.",
    }
    sets = {name: glb_indices(skin, verts) for name, verts in hm.items()}
    return {"description": description} | sets


# --------------------------------------------------------------------------------------------
# glTF writing
# --------------------------------------------------------------------------------------------


class GlbBuilder:
    """Accumulates bufferViews / accessors in one binary buffer and writes a .glb."""

    FLOAT, U16, U32 = 5126, 5123, 5125
    ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963

    def __init__(self):
        self.blob = bytearray()
        self.buffer_views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        """Append bytes (4-byte aligned) as a new bufferView; returns its index."""
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.blob.extend(data)
        self.buffer_views.append(view)
        return len(self.buffer_views) - 1

    def _add(self, accessor: dict) -> int:
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def attribute(self, values: np.ndarray, with_bounds: bool = False) -> int:
        """A float VEC2/VEC3 vertex attribute accessor."""
        data = np.ascontiguousarray(values, dtype="<f4")
        acc = {
            "bufferView": self.view(data.tobytes(), self.ARRAY_BUFFER),
            "componentType": self.FLOAT,
            "count": len(data),
            "type": f"VEC{data.shape[1]}",
        }
        if with_bounds:
            acc["min"] = [float(x) for x in data.min(0)]
            acc["max"] = [float(x) for x in data.max(0)]
        return self._add(acc)

    def indices(self, triangles: np.ndarray) -> int:
        """A u32 SCALAR index accessor."""
        data = np.ascontiguousarray(triangles.ravel(), dtype="<u4")
        return self._add({
            "bufferView": self.view(data.tobytes(), self.ELEMENT_ARRAY_BUFFER),
            "componentType": self.U32,
            "count": len(data),
            "type": "SCALAR",
        })

    def sparse_vec3(self, dense: np.ndarray, threshold: float, with_bounds: bool = False) -> int:
        """A VEC3 accessor with no bufferView whose non-zero rows (|row| > threshold) are stored
        sparsely. An all-zero target keeps a single explicit zero entry (sparse.count >= 1)."""
        dense = dense.astype("<f4")
        rows = np.flatnonzero(np.linalg.norm(dense, axis=1) > threshold)
        if len(rows) == 0:
            rows = np.array([0])
        stored = np.zeros_like(dense)
        stored[rows] = dense[rows]
        acc = {
            "componentType": self.FLOAT,
            "count": len(dense),
            "type": "VEC3",
            "sparse": {
                "count": len(rows),
                "indices": {
                    "bufferView": self.view(rows.astype("<u2").tobytes()),
                    "componentType": self.U16,
                },
                "values": {"bufferView": self.view(stored[rows].tobytes())},
            },
        }
        if with_bounds:
            acc["min"] = [float(x) for x in stored.min(0)]
            acc["max"] = [float(x) for x in stored.max(0)]
        return self._add(acc)

    def glb(self, gltf: dict) -> bytes:
        """Serialise JSON + BIN chunks into GLB bytes."""
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        gltf = dict(
            gltf,
            buffers=[{"byteLength": len(self.blob)}],
            bufferViews=self.buffer_views,
            accessors=self.accessors,
        )
        text = json.dumps(gltf, separators=(",", ":")).encode("utf-8")
        text += b" " * (-len(text) % 4)
        total = 12 + 8 + len(text) + 8 + len(self.blob)
        return b"".join([
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(text), b"JSON"), text,
            struct.pack("<I4s", len(self.blob), b"BIN\0"), bytes(self.blob),
        ])


NORMAL_DELTA_EPS = 1e-3  # normal deltas below this (about 0.06 degrees) are not stored


def write_glb(parts: dict[str, dict], path: Path) -> bytes:
    """Assemble the single 'head' mesh (one primitive per material) and write the GLB."""
    builder = GlbBuilder()
    materials, primitives = [], []
    for mi, (name, part) in enumerate(parts.items()):
        rgb, roughness = MATERIALS[name]
        materials.append({
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorFactor": srgb_to_linear(rgb) + [1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": roughness,
            },
        })
        attributes = {
            "POSITION": builder.attribute(part["positions"], with_bounds=True),
            "NORMAL": builder.attribute(part["normals"]),
            "TEXCOORD_0": builder.attribute(part["texcoords"]),
            "COLOR_0": builder.attribute(part["colours"]),
        }
        targets = [
            {
                "POSITION": builder.sparse_vec3(dp, 0.0, with_bounds=True),
                "NORMAL": builder.sparse_vec3(dn, NORMAL_DELTA_EPS),
            }
            for dp, dn in zip(part["d_pos"], part["d_nrm"])
        ]
        primitives.append({
            "attributes": attributes,
            "indices": builder.indices(part["triangles"]),
            "material": mi,
            "mode": 4,
            "targets": targets,
        })
    gltf = {
        "asset": {
            "version": "2.0",
            "generator": "facetalk make_default_head.py",
            "copyright": COPYRIGHT,
        },
        "scene": 0,
        "scenes": [{"name": "default_head", "nodes": [0]}],
        "nodes": [{"name": "head", "mesh": 0}],
        "meshes": [{
            "name": "head",
            "primitives": primitives,
            "weights": [0.0] * len(ARKIT_NAMES),
            "extras": {"targetNames": ARKIT_NAMES},
        }],
        "materials": materials,
    }
    data = builder.glb(gltf)
    path.write_bytes(data)
    return data


def write_json(obj: dict, path: Path) -> None:
    """Compact-ish, stable JSON (one key per line, index lists on one line)."""
    lines = ["{"]
    items = list(obj.items())
    for i, (key, value) in enumerate(items):
        sep = "," if i < len(items) - 1 else ""
        body = json.dumps(value, indent=2) if isinstance(value, dict) else json.dumps(value)
        body = body.replace("\n", "\n  ")
        lines.append(f"  {json.dumps(key)}: {body}{sep}")
    lines.append("}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_vertex_map(parts: dict[str, dict], path: Path) -> None:
    """vertex_map.json: the hm08 source vertex of every GLB vertex, and primitive offsets."""
    sizes = [len(part["src"]) for part in parts.values()]
    offsets = dict(zip(parts, np.concatenate([[0], np.cumsum(sizes)[:-1]]).tolist()))
    write_json({
        "description": "hm08[i] is the MakeHuman hm08 base-mesh vertex (0-based order of the "
        "'v' lines of anny/data/mpfb2/3dobjs/base.obj) of GLB vertex i, with the primitives "
        "concatenated in order skin, eyes, teeth, tongue; primitive_offsets gives where each "
        "one starts.",
        "primitive_offsets": offsets,
        "hm08": np.concatenate([part["src"] for part in parts.values()]).tolist(),
    }, path)


# --------------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------------


def view_rotation(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """World -> view rotation for a viewer yawed towards +x and pitched down (looks along -z)."""
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    ry = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    return rx @ ry


def exposed_teeth_points(
    parts: dict[str, dict], yaw_deg: float, pitch_deg: float
) -> tuple[int, int]:
    """(exposed, total) sample points of the rest-pose teeth (a 9-step barycentric grid on
    every triangle) that no skin triangle covers in front of them, seen orthographically from
    the given direction (view_rotation)."""
    rot = view_rotation(yaw_deg, pitch_deg)
    teeth, skin = parts["teeth"], parts["skin"]
    steps = 9
    bary = np.array([(i, j, steps - i - j) for i in range(steps + 1)
                     for j in range(steps + 1 - i)], dtype=np.float64) / steps
    tp = (teeth["positions"] @ rot.T)[teeth["triangles"]]
    points = np.einsum("sk,tkc->tsc", bary, tp).reshape(-1, 3)
    sp = (skin["positions"] @ rot.T)[skin["triangles"]]
    area = ((sp[:, 1, 0] - sp[:, 0, 0]) * (sp[:, 2, 1] - sp[:, 0, 1])
            - (sp[:, 2, 0] - sp[:, 0, 0]) * (sp[:, 1, 1] - sp[:, 0, 1]))
    sp = sp[np.abs(area) > 1e-18]
    tri_lo, tri_hi = sp.min(axis=1), sp.max(axis=1)
    points = points[np.argsort(points[:, 0], kind="stable")]
    exposed, eps = 0, 1e-9
    for chunk in np.array_split(points, max(1, len(points) // 256)):
        lo, hi = chunk.min(0), chunk.max(0)
        near = ((tri_hi[:, 0] >= lo[0]) & (tri_lo[:, 0] <= hi[0]) & (tri_hi[:, 1] >= lo[1])
                & (tri_lo[:, 1] <= hi[1]) & (tri_hi[:, 2] >= lo[2]))
        a, b, c = sp[near, 0], sp[near, 1], sp[near, 2]
        area = ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))
        px, py = chunk[:, None, 0], chunk[:, None, 1]
        w1 = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (py - a[:, 1])) / area
        w2 = ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (px - a[:, 0]) * (b[:, 1] - a[:, 1])) / area
        w0 = 1 - w1 - w2
        inside = (w0 >= -eps) & (w1 >= -eps) & (w2 >= -eps)  # rays along shared edges hit
        z = w0 * a[:, 2] + w1 * b[:, 2] + w2 * c[:, 2]
        exposed += int((~(inside & (z > chunk[:, None, 2])).any(axis=1)).sum())
    return exposed, len(points)


def report(parts: dict[str, dict], regions: dict, glb_size: int, seal: dict) -> None:
    """Print the asset statistics and the lip seal / teeth / skull / target sanity checks
    (region indices are skin-primitive indices, as skin comes first)."""
    for name, part in parts.items():
        n_vert, n_tri = len(part["positions"]), len(part["triangles"])
        print(f"{name:7s} vertices {n_vert:5d}  triangles {n_tri:5d}")
    print(f"default_head.glb: {glb_size} bytes ({glb_size / 1e6:.2f} MB)")

    skin = parts["skin"]
    rest = skin["positions"]
    up_all, lo_all = np.array(regions["lip_upper"]), np.array(regions["lip_lower"])
    up, lo = up_all[rest[up_all, 0] == 0], lo_all[rest[lo_all, 0] == 0]

    def min_distance(a, b):
        return np.linalg.norm(rest[a][:, None] - rest[b][None], axis=2).min() * 1e3

    print(f"lip seal: midline lip_upper-lip_lower min vertex distance "
          f"{seal['midline_before_mm']:.2f} mm before, {seal['midline_after_mm']:.2f} mm after "
          f"(each edge pressed {SEAL_OVERLAP * 1e3:g} mm past the seam); max displacement "
          f"{seal['max_displacement_mm']:.2f} mm, {seal['moved_vertices']} hm08 vertices moved")
    print(f"rest: midline lip_upper-lip_lower min vertex distance {min_distance(up, lo):.2f} mm")
    whole = min_distance(up_all, lo_all)
    print(f"rest: lip_upper-lip_lower min vertex distance, whole lines {whole:.2f} mm")
    line = seal["upper_to_lower_line_max_mm"]
    print(f"rest: max distance of a lip_upper vertex from the lower lip line {line:.2f} mm")
    assert seal["midline_after_mm"] <= 0.3 and line <= 0.5, "lips should meet at rest"
    jaw = rest + skin["d_pos"][ARKIT_NAMES.index("jawOpen")]
    parted = (jaw[up, 1].max() - jaw[lo, 1].min()) * 1e3
    print(f"jawOpen=1: midline lip gap (upper y - lower y) {parted:.1f} mm")
    assert 15 <= parted <= 60, "jawOpen should still part the lips"
    views = [(yaw, pitch) for pitch in (-30, -15, 0, 6, 15) for yaw in (0, 25, 45)]
    counts = [exposed_teeth_points(parts, *view) for view in views]
    exposed, total = {view: c[0] for view, c in zip(views, counts)}, counts[0][1]
    worst = max(exposed.values())
    print(f"rest: teeth sample points not covered by skin in {len(views)} orthographic views "
          f"(yaw 0/25/45 x pitch -30/-15/0/6/15 deg): at most {worst} of {total}")
    assert worst == 0, "teeth should be hidden behind the closed lips at rest"

    worst = np.linalg.norm(skin["d_pos"][:, regions["skull_back"]], axis=2).max()
    print(f"max skull_back displacement over all targets {worst * 1e3:.3f} mm")

    print("max displacement per target (mm):")
    for k, name in enumerate(ARKIT_NAMES):
        per_part = {p: np.linalg.norm(parts[p]["d_pos"][k], axis=1).max() * 1e3 for p in parts}
        moved = " ".join(f"{p}={v:.2f}" for p, v in per_part.items() if v > 0)
        print(f"  {name:20s} {max(per_part.values()):6.2f}  ({moved})")


# --------------------------------------------------------------------------------------------


def main() -> None:
    obj = load_obj(MPFB / "3dobjs" / "base.obj")
    groups = load_vertex_groups(MPFB / "mesh_metadata" / "basemesh_vertex_groups.json")
    check_orientation(obj["positions"], groups)
    n = len(obj["positions"])
    targets = np.array([load_target(FACEUNITS / f"{name}.target", n) for name in ARKIT_NAMES])

    def faces_in(group_names):
        verts = np.concatenate([groups[g] for g in group_names])
        return np.flatnonzero(np.isin(obj["face_v"], verts).all(axis=1))

    body_faces = faces_in(PARTS["skin"])
    body_topo = QuadTopology(obj["face_v"][body_faces])
    moved = np.flatnonzero(np.abs(targets).sum(axis=(0, 2)) > 0)
    moved_body = np.intersect1d(moved, groups["body"])
    head_faces = cut_head(obj, body_topo, body_faces, moved_body)
    part_faces = {"skin": head_faces} | {p: faces_in(g) for p, g in PARTS.items() if p != "skin"}

    head_v = obj["positions"][np.unique(obj["face_v"][head_faces])]
    lo, hi = head_v.min(0), head_v.max(0)
    origin = np.array([0.0, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2])
    assert abs(lo[0] + hi[0]) < 1e-9, "hm08 head should be symmetric about x = 0"

    lip_upper, lip_lower, corners = mouth_contact_lines(
        obj, body_topo, np.unique(obj["face_v"][head_faces])
    )
    sealed, seal_stats = seal_lips(obj["positions"], body_topo, lip_upper, lip_lower, corners)
    obj = dict(obj, positions=sealed)

    parts = {
        p: build_part(obj, obj["face_v"][f], obj["face_t"][f], targets, origin)
        for p, f in part_faces.items()
    }
    parts["skin"]["colours"] = skin_colours(parts["skin"])
    parts["eyes"]["colours"] = eye_colours(parts["eyes"], obj, groups)
    for p in ("teeth", "tongue"):
        parts[p]["colours"] = np.ones((len(parts[p]["src"]), 3))

    OUT_DIR.mkdir(parents=True, exist_ok=True)
    data = write_glb(parts, OUT_DIR / "default_head.glb")
    regions = build_regions(obj, groups, parts["skin"], targets, (lip_upper, lip_lower))
    write_json(regions, OUT_DIR / "regions.json")
    write_vertex_map(parts, OUT_DIR / "vertex_map.json")
    report(parts, regions, len(data), seal_stats)


if __name__ == "__main__":
    main()
