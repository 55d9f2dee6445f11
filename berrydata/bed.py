"""The bed around the plant: its neighbours along the row, the look of its plastic mulch and of the
ground between the beds (the recipe's ``[bed]``).

The paper renders one plant alone at the centre of a long raised bed of black mulch. A field row has
plants every 0.25-0.4 m along the bed, and a phone held over it sees several of them, all with berries
(all labelled in a photograph). ``sample_bed`` draws, for plant i of a dataset, ``neighbours`` plants on
each side along the row (x), each from ``seeds.neighbour_rng`` (never a plant of the dataset, so that no
plant is shared between splits) at a spacing drawn per gap, shifted by up to ``jitter`` metres; the row
becomes one ``plant.Plant`` (``plant.plant_row``: plant i first, its berries keep their ids), so every
berry of every plant in view is drawn, measured and annotated like the plant's own.

The bed's look (``BedLook``), drawn per plant from ``seeds.bed_rng``: the mulch's tone (black, silver or
white film: ``mesh.MULCH_TONES``), its wrinkles (the bed's top as a height field of random folds, up
to ``wrinkles`` metres deep, smooth near each crown's planting hole), its glare (``gloss``: a white
highlight of the sun, strongest on the folds that face it; gl only: TinyRenderer draws no glare), and the
ground's soil ("dirt", brown, or "sand", pale). Defaults: the paper's lone plant on a flat black bed
over brown dirt, and nothing drawn from either generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import RecipeError, recipe_range
from .camera import frustum_meets
from .mesh import _mesh, box_mesh, merge, transformed
from .plant import Plant, PlantConfig, generate_plant, plant_bounds, plant_row
from .seeds import bed_rng, neighbour_rng

__all__ = ["BedConfig", "BedLook", "MULCHES", "GROUNDS", "sample_bed", "seen_or_shadowed", "bed_top_mesh", "beds_mesh"]

MULCHES = {"black": "mulch", "silver": "mulch_silver", "white": "mulch_white"}  # tone -> texture
GROUNDS = ("dirt", "sand")


def _names(name, v, known):
    if isinstance(v, str):
        v = (v,)
    if not (isinstance(v, (tuple, list)) and v and all(isinstance(x, str) for x in v)):
        raise RecipeError(f"bed.{name} must be a list of names, got {v!r}")
    for x in v:
        if x not in known:
            raise RecipeError(f"bed.{name}: unknown {x!r} (known: {', '.join(known)})")
    return tuple(v)


@dataclass(frozen=True)
class BedConfig:
    """The row and the bed's looks; each look drawn per plant, uniformly among the names given."""

    neighbours: int = 0  # plants on each side of the plant along the row (0: the paper's lone plant)
    spacing: tuple[float, float] = (0.3, 0.3)  # metres between neighbouring crowns, U(range) per gap
    jitter: float = 0.0  # metres: each neighbour shifted by U(-jitter, jitter) along and across the row
    mulch: tuple[str, ...] = ("black",)  # film tones, one drawn per plant: black, silver, white
    wrinkles: tuple[float, float] = (0.0, 0.0)  # metres: depth of the film's folds, U(range) per plant
    gloss: tuple[float, float] = (0.0, 0.0)  # strength of the sun's glare on the film, U(range) per plant (gl)
    ground: tuple[str, ...] = ("dirt",)  # the soil between the beds, one drawn per plant: dirt, sand
    beds: int = 0  # beds beside the plant's on each side, parallel to it, planted as its row (0: one bed)
    bed_pitch: tuple[float, float] = (1.2, 1.5)  # metres between neighbouring beds' centres, U(range) per gap

    def __post_init__(self):
        if isinstance(self.neighbours, bool) or not (isinstance(self.neighbours, int) and 0 <= self.neighbours <= 20):
            raise RecipeError(f"bed.neighbours must be an integer in [0, 20], got {self.neighbours!r}")
        object.__setattr__(self, "spacing", recipe_range("bed", "spacing", self.spacing, 0.05, 3.0))
        if not (isinstance(self.jitter, (int, float)) and 0 <= self.jitter <= 1):
            raise RecipeError(f"bed.jitter must be in [0, 1] metres, got {self.jitter!r}")
        object.__setattr__(self, "mulch", _names("mulch", self.mulch, tuple(MULCHES)))
        object.__setattr__(self, "wrinkles", recipe_range("bed", "wrinkles", self.wrinkles, 0.0, 0.05))
        object.__setattr__(self, "gloss", recipe_range("bed", "gloss", self.gloss, 0.0, 2.0))
        object.__setattr__(self, "ground", _names("ground", self.ground, GROUNDS))
        if isinstance(self.beds, bool) or not (isinstance(self.beds, int) and 0 <= self.beds <= 2):
            raise RecipeError(f"bed.beds must be an integer in [0, 2], got {self.beds!r}")
        object.__setattr__(self, "bed_pitch", recipe_range("bed", "bed_pitch", self.bed_pitch, 0.3, 1.8))

    @property
    def is_paper(self) -> bool:
        """Whether this is the paper's bed (nothing drawn from ``bed_rng`` or ``neighbour_rng``)."""
        return self == BedConfig()


@dataclass(frozen=True)
class BedLook:
    """One plant's bed: textures by name (``scene.scene_textures``), fold depth, glare, fold seed."""

    mulch: str = "mulch"
    ground: str = "dirt"
    wrinkles: float = 0.0
    gloss: float = 0.0
    folds: int = 0  # the seed of the folds' pattern
    hole: float = 0.06  # metres: the radius of each planting hole (the paper's 6 cm; a field bed's is cut to the crown)
    beds: tuple[float, ...] = ()  # metres: the y of each other bed's centre (``BedConfig.beds``; the plant's at 0)
    top: float | None = None  # metres: the highest point of every plant of the beds, kept or not (``sample_bed``)

    def to_json(self) -> dict:
        return {"mulch": self.mulch, "ground": self.ground, "wrinkles": round(self.wrinkles, 5),
                "gloss": round(self.gloss, 4), **({"beds": [round(y, 4) for y in self.beds]} if self.beds else {})}


def _row_places(cfg: BedConfig, rng: np.random.Generator, x0: float, y: float) -> list[tuple[float, float]]:
    """The (x, y) of ``cfg.neighbours`` plants on each side of a crown at (x0, y) along its row (x), first
    the +x side, then the -x side: a spacing drawn per gap, each shifted by up to ``jitter``."""
    places = []
    for side in (1, -1):
        x = x0
        for _ in range(cfg.neighbours):
            x += side * rng.uniform(*cfg.spacing)
            j = rng.uniform(-cfg.jitter, cfg.jitter, 2)
            places.append((x + float(j[0]), y + float(j[1])))
    return places


def sample_bed(cfg: BedConfig, plant_cfg: PlantConfig, seed: int, plant: Plant, views=None,
               ground: float = 0.0) -> tuple[Plant, BedLook]:
    """The row around ``plant`` (plant i of the dataset of ``seed``), the other beds' rows, and its bed's look.

    Every neighbour's place is drawn (from ``bed_rng``) and its model generated (``neighbour_rng``, by
    its place's number ``k``), but with ``views`` (pairs of a camera and its sun's direction) only the
    neighbours that one of those views can see or be shadowed by are kept (``seen_or_shadowed``, ``ground``
    the height of the lowest surface a shadow falls on): a neighbour left out draws no pixel of any of
    them, so their images are those of every neighbour, and building the world costs what is seen. The
    paper's bed (``cfg.is_paper``) gives ``plant`` itself and ``BedLook()``, drawing nothing."""
    if cfg.is_paper:
        return plant, BedLook()
    rng = bed_rng(seed, plant.plant_id)
    look = BedLook(MULCHES[cfg.mulch[int(rng.integers(len(cfg.mulch)))]], cfg.ground[int(rng.integers(len(cfg.ground)))],
                   float(rng.uniform(*cfg.wrinkles)), float(rng.uniform(*cfg.gloss)), int(rng.integers(2 ** 31)), 0.03)
    places = _row_places(cfg, rng, 0.0, 0.0)  # (x, y) of each neighbour, numbered from 1 in drawing order
    if cfg.beds:  # drawn after the row: a recipe without other beds draws what it drew before
        beds = []
        for side in (1, -1):
            y = 0.0
            for _ in range(cfg.beds):
                y += side * rng.uniform(*cfg.bed_pitch)
                beds.append(y)
                x0 = rng.uniform(-0.5, 0.5) * cfg.spacing[1]  # the other row's plants are not abreast of these
                j = rng.uniform(-cfg.jitter, cfg.jitter, 2)
                places.append((x0 + float(j[0]), y + float(j[1])))
                places += _row_places(cfg, rng, x0, y)
        look = replace(look, beds=tuple(beds))
    models = [generate_plant(plant_cfg, neighbour_rng(seed, plant.plant_id, k), plant.plant_id)
              for k in range(1, len(places) + 1)]
    d = np.array([[0.0, 0.0, 0.0]] + [[x, y, 0.0] for x, y in places])
    b = [plant_bounds(m, plant_cfg.leaflet_size) for m in [plant, *models]]
    lo, hi = np.array([x[0] for x in b]) + d, np.array([x[1] for x in b]) + d
    look = replace(look, top=round(float(hi[:, 2].max()), 6))  # the shadows' reach, culled or not
    keep = [True] * len(models)
    if views is not None and models:
        seen = seen_or_shadowed([c for c, _ in views], [s for _, s in views], lo, hi, min(ground, float(lo[:, 2].min())))
        keep = seen[1:].tolist()
    kept = [k for k in range(len(models)) if keep[k]]
    if not kept:
        return plant, look
    return plant_row([plant] + [models[k] for k in kept], [(0.0, 0.0)] + [places[k] for k in kept]), look


def seen_or_shadowed(cameras, suns, lo: np.ndarray, hi: np.ndarray, z_low: float) -> np.ndarray:
    """Which of the boxes ``lo``, ``hi`` (P, 3) metres one of the cameras may see, or may see the shadow
    of under its sun (a direction towards the light, one per camera) on a surface no lower than
    ``z_low``: (P,) bool (``camera.frustum_meets`` of each box and of the box swept away from the sun down
    to ``z_low``). A box it clears draws no pixel of those views; a sun at the horizon keeps every box."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    keep = np.zeros(len(lo), bool)
    for cam, sun in zip(cameras, suns, strict=True):
        d = np.asarray(sun, float)
        d = d / np.linalg.norm(d)
        if d[2] <= 1e-3:
            return np.ones(len(lo), bool)
        mvp = cam.world_to_clip()
        shift = -d[None] * ((hi[:, 2] - z_low) / d[2])[:, None]  # the top's shadow on the lowest surface
        keep |= frustum_meets(mvp, lo, hi) | frustum_meets(mvp, np.minimum(lo, lo + shift), np.maximum(hi, hi + shift))
    return keep


def bed_top_mesh(length: float, width: float, crowns, look: BedLook, cell: float = 0.02):
    """The bed's top (z <= 0) as a height field over [-length/2, length/2] x [-width/2, width/2], folded
    ``look.wrinkles`` metres deep at most (flat within 5 cm of each crown, for the planting hole) and
    textured as ``mesh.box_mesh``'s top (u 0-4 along, v 0.3-0.7 across)."""
    nx, ny = int(math.ceil(length / cell)) + 1, max(2, int(math.ceil(width / cell)) + 1)
    x = np.linspace(-length / 2, length / 2, nx)
    y = np.linspace(-width / 2, width / 2, ny)
    X, Y = np.meshgrid(x, y, indexing="ij")
    rng = np.random.default_rng(look.folds)
    h = np.zeros_like(X)
    for k in range(8):  # folds mostly along the row (the film is pulled taut along it), some across
        along = k < 5
        ang = rng.normal(0.0, 0.35) + (0.0 if along else math.pi / 2)
        wl = rng.uniform(0.04, 0.12) if along else rng.uniform(0.08, 0.3)
        # the fold's ridge runs along ``ang``: the height varies across it
        u = -X * math.sin(ang) + Y * math.cos(ang)
        h += rng.uniform(0.4, 1.0) * np.sin(2 * math.pi * u / wl + rng.uniform(0, 2 * math.pi)) ** 8
    h /= h.max() if h.max() > 0 else 1.0
    for cx, cy in crowns:
        h *= 1.0 - np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / 0.05 ** 2)
    Z = -look.wrinkles * h
    V = np.stack([X, Y, Z], -1).reshape(-1, 3)
    i = np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)[None, :]
    i = i.ravel()
    F = np.concatenate([np.stack([i, i + ny, i + ny + 1], 1), np.stack([i, i + ny + 1, i + 1], 1)])
    uv = np.stack([4.0 * (X + length / 2) / length, 0.3 + 0.4 * (Y + width / 2) / width], -1).reshape(-1, 2)
    return _mesh(V, F, uv)


def beds_mesh(look: BedLook, width: float, height: float, crowns, length: float = 8.0):
    """The plant's bed and the others beside it (``look.beds``) as one mesh: each a raised box ``width``
    metres across and ``height`` high along x (``mesh.box_mesh``), its top folded where ``look.wrinkles``
    (``bed_top_mesh``, each bed's folds its own, flat at the crowns on it)."""
    parts = []
    for i, y in enumerate((0.0, *look.beds)):
        if look.wrinkles > 0:
            on = [(cx, cy - y) for cx, cy in crowns if abs(cy - y) < width]
            m = merge([bed_top_mesh(length, width, on, replace(look, folds=look.folds + i)),
                       box_mesh(length, width, 0.0, -height, 0.1, with_top=False)])
        else:
            m = box_mesh(length, width, 0.0, -height, 0.1)
        parts.append(m if i == 0 else transformed(m, np.eye(3), (0.0, y, 0.0)))
    return parts[0] if len(parts) == 1 else merge(parts)
