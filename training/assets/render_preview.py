#!/usr/bin/env python3
"""Render a preview sheet of assets/face/default_head.glb with a small numpy rasteriser.

Panels: neutral, jawOpen, smile, pucker -> docs/images/default_head.png (deterministic).
Run: python training/assets/render_preview.py [--glb PATH] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import struct
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

REPO = Path(__file__).resolve().parents[2]

PANELS = [
    ("neutral", {}),
    ("jawOpen = 1", {"jawOpen": 1.0}),
    ("smile (mouthSmileLeft/Right = 1)", {"mouthSmileLeft": 1.0, "mouthSmileRight": 1.0}),
    ("mouthPucker = 1", {"mouthPucker": 1.0}),
]
PANEL_PX = 512
SUPERSAMPLE = 2
YAW_DEG = 25.0  # camera moved towards the character's left (+x)
PITCH_DEG = 6.0  # camera slightly above
CAMERA_DISTANCE = 0.9  # metres
VIEW_HEIGHT = 0.34  # metres visible vertically at the origin
BACKGROUND = np.array([0.80, 0.82, 0.85])  # linear

# Light directions in camera space (x right, y up, z towards the viewer), pointing at the light.
KEY_DIR = np.array([-0.45, 0.55, 0.70])
FILL_DIR = np.array([0.70, 0.05, 0.55])
KEY, FILL, AMBIENT = 0.85, 0.30, 0.18

COMPONENTS = {5126: "<f4", 5125: "<u4", 5123: "<u2"}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


# --------------------------------------------------------------------------------------------
# GLB reading
# --------------------------------------------------------------------------------------------


def read_glb(path: Path) -> tuple[dict, bytes]:
    """Split a .glb into its JSON document and BIN chunk."""
    data = path.read_bytes()
    magic, _, _ = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF", "not a GLB file"
    json_len, _ = struct.unpack_from("<I4s", data, 12)
    gltf = json.loads(data[20:20 + json_len])
    bin_len, _ = struct.unpack_from("<I4s", data, 20 + json_len)
    start = 28 + json_len
    return gltf, data[start:start + bin_len]


def read_view(gltf: dict, blob: bytes, ref: dict, dtype: str, count: int) -> np.ndarray:
    """`count` tightly packed values of `dtype` at an accessor-like {bufferView, byteOffset}."""
    view = gltf["bufferViews"][ref["bufferView"]]
    start = view.get("byteOffset", 0) + ref.get("byteOffset", 0)
    return np.frombuffer(blob, dtype=dtype, count=count, offset=start)


def read_accessor(gltf: dict, blob: bytes, index: int) -> np.ndarray:
    """A dense (count, width) float array for an accessor, sparse substitution applied."""
    acc = gltf["accessors"][index]
    width = WIDTH[acc["type"]]
    dtype = COMPONENTS[acc["componentType"]]
    n = acc["count"] * width
    if "bufferView" in acc:
        values = read_view(gltf, blob, acc, dtype, n).astype(np.float64).reshape(-1, width)
    else:
        values = np.zeros((acc["count"], width))
    sparse = acc.get("sparse")
    if sparse:
        idx, count = sparse["indices"], sparse["count"]
        rows = read_view(gltf, blob, idx, COMPONENTS[idx["componentType"]], count)
        vals = read_view(gltf, blob, sparse["values"], dtype, count * width)
        values[rows.astype(np.int64)] = vals.reshape(-1, width)
    return values


def load_head(path: Path) -> tuple[list[dict], list[str]]:
    """The head mesh's primitives (geometry, albedo, morph targets) and its target names."""
    gltf, blob = read_glb(path)
    mesh = gltf["meshes"][0]
    prims = []
    for prim in mesh["primitives"]:
        attrs = prim["attributes"]
        material = gltf["materials"][prim["material"]]
        base = np.array(material["pbrMetallicRoughness"]["baseColorFactor"][:3])
        positions = read_accessor(gltf, blob, attrs["POSITION"])
        colour = np.ones((len(positions), 3))
        if "COLOR_0" in attrs:
            colour = read_accessor(gltf, blob, attrs["COLOR_0"])[:, :3]
        prims.append({
            "positions": positions,
            "normals": read_accessor(gltf, blob, attrs["NORMAL"]),
            "albedo": base * colour,
            "triangles": read_accessor(gltf, blob, prim["indices"]).astype(np.int64).reshape(-1, 3),
            "d_pos": [read_accessor(gltf, blob, t["POSITION"]) for t in prim["targets"]],
            "d_nrm": [read_accessor(gltf, blob, t["NORMAL"]) for t in prim["targets"]],
        })
    return prims, mesh["extras"]["targetNames"]


def posed(prim: dict, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and unit normals with the morph-target weights applied."""
    pos = prim["positions"].copy()
    nrm = prim["normals"].copy()
    for w, dp, dn in zip(weights, prim["d_pos"], prim["d_nrm"]):
        if w:
            pos += w * dp
            nrm += w * dn
    return pos, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


# --------------------------------------------------------------------------------------------
# Rasterising
# --------------------------------------------------------------------------------------------


def camera_rotation() -> np.ndarray:
    """World -> camera rotation for a camera yawed towards +x and pitched down a little."""
    yaw, pitch = np.radians(YAW_DEG), np.radians(PITCH_DEG)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    ry = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    return rx @ ry


def project(points_cam: np.ndarray, size: int) -> np.ndarray:
    """Perspective projection of camera-space points to (px, py, depth)."""
    depth = CAMERA_DISTANCE - points_cam[:, 2]
    focal = size * CAMERA_DISTANCE / VIEW_HEIGHT
    px = size / 2 + focal * points_cam[:, 0] / depth
    py = size / 2 - focal * points_cam[:, 1] / depth
    return np.stack([px, py, depth], axis=1)


def shade(normals: np.ndarray, albedo: np.ndarray) -> np.ndarray:
    """Two-sided Lambert key + fill + ambient, normals in camera space."""
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    n = np.where(n[:, 2:3] < 0, -n, n)
    key = np.clip(n @ (KEY_DIR / np.linalg.norm(KEY_DIR)), 0, None)
    fill = np.clip(n @ (FILL_DIR / np.linalg.norm(FILL_DIR)), 0, None)
    return albedo * (AMBIENT + KEY * key + FILL * fill)[:, None]


def covered_pixels(p: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels (ys, xs) whose centres lie inside screen triangle p (3x3), with barycentrics."""
    x0, y0 = np.maximum(np.floor(p[:, :2].min(0)).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(p[:, :2].max(0)).astype(int), size - 1)
    (ax, ay), (bx, by), (cx, cy) = p[0, :2], p[1, :2], p[2, :2]
    area = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
    if x0 > x1 or y0 > y1 or abs(area) < 1e-12:
        return np.empty(0, int), np.empty(0, int), np.empty((0, 3))
    ys, xs = np.mgrid[y0:y1 + 1, x0:x1 + 1]
    px, py = xs + 0.5, ys + 0.5
    w1 = ((px - ax) * (cy - ay) - (cx - ax) * (py - ay)) / area
    w2 = ((bx - ax) * (py - ay) - (px - ax) * (by - ay)) / area
    w0 = 1 - w1 - w2
    inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
    bary = np.stack([w0[inside], w1[inside], w2[inside]], axis=1)
    return ys[inside], xs[inside], bary


def rasterise(meshes: list[tuple], size: int) -> np.ndarray:
    """Z-buffered linear RGB image of (screen xyz, camera normals, albedo, triangles) meshes,
    with normals and albedo interpolated per pixel."""
    image = np.tile(BACKGROUND, (size, size, 1))
    zbuf = np.full((size, size), np.inf)
    for screen, normals, albedo, tris in meshes:
        for tri in tris:
            ys, xs, bary = covered_pixels(screen[tri], size)
            z = bary @ screen[tri, 2]
            closer = z < zbuf[ys, xs]
            ys, xs, bary = ys[closer], xs[closer], bary[closer]
            zbuf[ys, xs] = z[closer]
            image[ys, xs] = shade(bary @ normals[tri], bary @ albedo[tri])
    return image


def to_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] RGB -> 8-bit sRGB."""
    c = np.clip(linear, 0, 1)
    srgb = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    return np.round(srgb * 255).astype(np.uint8)


def render_panel(prims: list[dict], names: list[str], weights_by_name: dict) -> Image.Image:
    """One shaded view of the head with the given morph weights."""
    weights = np.zeros(len(names))
    for name, w in weights_by_name.items():
        weights[names.index(name)] = w
    rot = camera_rotation()
    size = PANEL_PX * SUPERSAMPLE
    meshes = []
    for prim in prims:
        pos, nrm = posed(prim, weights)
        meshes.append((project(pos @ rot.T, size), nrm @ rot.T, prim["albedo"], prim["triangles"]))
    image = Image.fromarray(to_srgb8(rasterise(meshes, size)))
    return image.resize((PANEL_PX, PANEL_PX), Image.Resampling.BOX)


def contact_sheet(panels: list[tuple[str, Image.Image]]) -> Image.Image:
    """2x2 sheet of labelled panels."""
    sheet = Image.new("RGB", (2 * PANEL_PX, 2 * PANEL_PX))
    font = ImageFont.load_default(size=22)
    for i, (label, panel) in enumerate(panels):
        draw = ImageDraw.Draw(panel)
        draw.text((14, 10), label, fill=(30, 30, 36), font=font)
        sheet.paste(panel, ((i % 2) * PANEL_PX, (i // 2) * PANEL_PX))
    return sheet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--glb", type=Path, default=REPO / "assets/face/default_head.glb")
    parser.add_argument("--out", type=Path, default=REPO / "docs/images/default_head.png")
    args = parser.parse_args()
    prims, names = load_head(args.glb)
    panels = [(label, render_panel(prims, names, w)) for label, w in PANELS]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    contact_sheet(panels).save(args.out, optimize=True)
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
