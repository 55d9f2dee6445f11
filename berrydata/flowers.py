"""Flowers and buds as a mesh and a texture (the plant model's ``plant.Flower``; ``scene`` draws them
as one body with the texture "flower"). Never annotated: they are what a detector must not call a
berry, and they hide what is behind them like any leaf.

Atlas (v up): petals in u < 0.5 (white, faint veins, a pale yellow base), the centre in u >= 0.5,
v >= 0.5 (yellow with darker stamens), buds and stalks in u >= 0.5, v < 0.5 (green).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import trimesh

from .mesh import _mesh, _noise, tubes_mesh
from .plant import Flower

__all__ = ["FLOWER_REGIONS", "flowers_mesh", "flower_texture"]

FLOWER_REGIONS = {"petal": (0.0, 0.0, 0.5, 1.0), "centre": (0.5, 0.5, 1.0, 1.0), "green": (0.5, 0.0, 1.0, 0.5)}
STALK_RADIUS = 0.0011  # metres


def _uv(region: str, u, v) -> np.ndarray:
    u0, v0, u1, v1 = FLOWER_REGIONS[region]
    mu, mv = 0.03 * (u1 - u0), 0.03 * (v1 - v0)
    return np.stack([u0 + mu + (u1 - u0 - 2 * mu) * np.asarray(u, float),
                     v0 + mv + (v1 - v0 - 2 * mv) * np.asarray(v, float)], -1)


def _frame(normal) -> np.ndarray:
    """Columns (x, y, n): an orthonormal frame whose third axis is ``normal``."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    ref = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, n)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(n, x), n], 1)


def _fan(points2d: np.ndarray, centre2d, lift: np.ndarray, R: np.ndarray, origin, region: str):
    """A double-sided triangle fan in the flower's plane: ``points2d`` (K, 2) rim, ``lift`` (K,) heights;
    (vertices, faces, uv) arrays."""
    k = len(points2d)
    local = np.vstack([[*centre2d, 0.0], np.column_stack([points2d, lift])])
    verts = local @ R.T + np.asarray(origin)
    rim = np.arange(1, k + 1)
    up = np.column_stack([np.zeros(k, int), rim, np.roll(rim, -1)])
    # both sides, each with vertices of its own (shared ones would average their normals to nothing)
    faces = np.vstack([up, up[:, ::-1] + k + 1])
    span = np.ptp(points2d, axis=0).max() or 1.0
    uv2 = (local[:, :2] - local[:, :2].min(0)) / span
    uv = _uv(region, uv2[:, 0], uv2[:, 1])
    return np.vstack([verts, verts]), faces, np.vstack([uv, uv])


_PETAL_T = np.linspace(0, 2 * math.pi, 10, endpoint=False)
_CENTRE_T = np.linspace(0, 2 * math.pi, 8, endpoint=False)


def _open_flower(f: Flower) -> list[tuple]:
    R, r = _frame(f.normal), f.radius
    parts = []
    t = _PETAL_T
    for k in range(5):  # five petals: ellipses round the centre, cupped a little upwards
        a = f.spin + 2 * math.pi * k / 5
        c, s = math.cos(a), math.sin(a)
        ex, ey = 0.5 * r * np.cos(t), 0.4 * r * np.sin(t)
        px, py = 0.52 * r * c + ex * c - ey * s, 0.52 * r * s + ex * s + ey * c
        lift = 0.18 * r * (np.hypot(px, py) / r) ** 2
        parts.append(_fan(np.column_stack([px, py]), (0.52 * r * c, 0.52 * r * s), lift, R, f.center, "petal"))
    t = _CENTRE_T
    centre = np.column_stack([0.28 * r * np.cos(t), 0.28 * r * np.sin(t)])
    parts.append(_fan(centre, (0.0, 0.0), np.full(8, 0.08 * r), R, np.asarray(f.center) + 0.0012 * R[:, 2], "centre"))
    return parts


@functools.lru_cache(maxsize=1)
def _subdivided_icosahedron():
    ico = trimesh.creation.icosahedron().subdivide()
    v, faces = np.array(ico.vertices), np.array(ico.faces)
    v.setflags(write=False)
    faces.setflags(write=False)
    return v, faces


def _sphere(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """``trimesh.creation.icosphere(subdivisions=1, radius=radius)``'s vertices and faces, the same
    numbers, without building the icosahedron each time."""
    v, faces = _subdivided_icosahedron()
    scalar = np.sqrt(np.dot(v ** 2, [1, 1, 1]))
    return v + (v / scalar.reshape((-1, 1))) * (float(radius) - scalar).reshape((-1, 1)), faces


def _bud(f: Flower) -> tuple:
    sphere, faces = _sphere(f.radius)
    v = sphere * np.array([1.0, 1.0, 1.3])  # a little taller than wide, along its normal
    R = _frame(f.normal)
    uvz = (v[:, 2] / (1.3 * f.radius) + 1) / 2
    ang = (np.arctan2(v[:, 1], v[:, 0]) / (2 * math.pi)) % 1.0
    return v @ R.T + np.asarray(f.center), faces, _uv("green", ang, uvz)


def flowers_mesh(flowers) -> trimesh.Trimesh | None:
    """Every flower, bud and stalk of a plant merged into one mesh (world metres), or None for none."""
    if not flowers:
        return None
    parts = []
    for f in flowers:
        parts += _open_flower(f) if f.is_open else [_bud(f)]
    stalks = tubes_mesh(np.stack([f.stalk for f in flowers]), STALK_RADIUS, 4, region=FLOWER_REGIONS["green"])
    parts.append((stalks.vertices, stalks.faces, stalks.visual.uv))
    offsets = np.cumsum([0] + [len(v) for v, _, _ in parts[:-1]])
    return _mesh(np.concatenate([v for v, _, _ in parts]), np.concatenate([fc + o for (_, fc, _), o in zip(parts, offsets)]),
                 np.concatenate([uv for _, _, uv in parts]))


def flower_texture(rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """The flower atlas (size, size, 3) uint8: petals, centre, green (see the module docstring)."""
    H = W = size
    tex = np.empty((H, W, 3), np.float32)
    h2, w2 = H // 2, W // 2
    tex[:, :w2] = np.array([244, 242, 232], np.float32)  # petals: warm white
    tex[:, :w2] += 7.0 * _noise(rng, (H, w2), 8)[..., None]
    tex[:, :w2] -= 18.0 * (np.abs(np.sin(np.linspace(0, 9 * math.pi, w2)))[None, :, None] ** 8)  # faint veins
    tex[h2:, w2:] = np.array([232, 196, 46], np.float32)  # centre: yellow ...
    dots = rng.random((H - h2, W - w2)) < 0.2
    tex[h2:, w2:][dots] = np.array([196, 150, 30], np.float32)  # ... with darker stamens
    tex[:h2, w2:] = np.array([92, 138, 58], np.float32) + 10.0 * _noise(rng, (h2, W - w2), 8)[..., None]
    return np.clip(tex, 0, 255).astype(np.uint8)
