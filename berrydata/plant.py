"""The plant model: pure data, sampled from a seeded generator.

A plant is a crown at the origin with leaf stems (petioles, three leaflets each) and berry
stems ending in berries that rest on or near the bed (z = 0). Distributions follow the original
implementation (``docs/original-implementation.md``); departures are named where they are.

Units: metres and radians. Orientations are unit quaternions (x, y, z, w) as pybullet uses.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from .errors import RecipeError

__all__ = ["Stage", "STAGES", "CATEGORIES", "LEAF_LOOKS", "RIPENESS_RAMP", "RIPE_ABOVE", "ripeness_rgb", "PlantConfig",
           "Berry", "LeafStem", "Flower", "Plant", "generate_plant",
           "plant_row", "plant_bounds"]

#: COCO categories: ids and names. The original's darknet classes were 0 = unripe, 1 = ripe.
CATEGORIES = ({"id": 1, "name": "unripe", "supercategory": "strawberry"},
              {"id": 2, "name": "ripe", "supercategory": "strawberry"})


@dataclass(frozen=True)
class Stage:
    """A ripeness stage: its label, mean flesh colour and the uniform range of its size scale."""

    name: str
    label: str  # "ripe" or "unripe"
    rgb: tuple[int, int, int]  # mean flesh colour, 0-255
    scale_range: tuple[float, float]  # the U(range) term of the radius scale

    @property
    def category_id(self) -> int:
        return 2 if self.label == "ripe" else 1


def _hsv_rgb(h_deg: float, s: float, v: float) -> tuple[int, int, int]:
    import colorsys

    r, g, b = colorsys.hsv_to_rgb(h_deg / 360.0, s, v)
    return (round(255 * r), round(255 * g), round(255 * b))


#: The seven stages of the original: two ripe reds, four unripe pinks of rising saturation
#: (hue ~8 deg, S 0.28 -> 0.47; value 0.85 is our choice), one pale green.
STAGES: tuple[Stage, ...] = (
    Stage("red_1", "ripe", (186, 81, 67), (0.60, 1.00)),
    Stage("red_2", "ripe", (170, 40, 27), (0.65, 1.00)),
    Stage("pink_1", "unripe", _hsv_rgb(8.0, 0.28, 0.86), (0.30, 0.80)),
    Stage("pink_2", "unripe", _hsv_rgb(8.0, 0.34, 0.86), (0.35, 0.85)),
    Stage("pink_3", "unripe", _hsv_rgb(8.0, 0.41, 0.86), (0.40, 0.90)),
    Stage("pink_4", "unripe", _hsv_rgb(8.0, 0.47, 0.86), (0.45, 0.95)),
    Stage("green", "unripe", (199, 209, 169), (0.10, 0.30)),
)
STAGE_INDEX = {s.name: i for i, s in enumerate(STAGES)}
RIPE_STAGES = tuple(i for i, s in enumerate(STAGES) if s.label == "ripe")
PINK_STAGES = tuple(i for i, s in enumerate(STAGES) if s.name.startswith("pink"))
GREEN_STAGES = (STAGE_INDEX["green"],)
BERRY_LOOKS = 3  # texture variants of a stage's berries (as many again with the sunlit look)
#: The stages in the order a berry ripens: a berry's continuous ripeness (``Berry.ripeness``,
#: ``PlantConfig.ripeness_spread``) is a position on this ramp, its colour the ramp's there
#: (``ripeness_rgb``, linear between the stages' colours), its stage and label the nearest stage's: a
#: berry is ripe exactly when its ripeness is above RIPE_ABOVE (half-way from pink_4 to red_1).
RIPENESS_RAMP = ("green", "pink_1", "pink_2", "pink_3", "pink_4", "red_1", "red_2")
RIPE_ABOVE = 4.5


def ripeness_rgb(ripeness: float) -> tuple[float, float, float]:
    """The flesh colour at ``ripeness`` on the ramp (0: green ... 6: red_2), between its two stages."""
    r = min(max(float(ripeness), 0.0), len(RIPENESS_RAMP) - 1.0)
    i = min(int(r), len(RIPENESS_RAMP) - 2)
    a, b = STAGES[STAGE_INDEX[RIPENESS_RAMP[i]]].rgb, STAGES[STAGE_INDEX[RIPENESS_RAMP[i + 1]]].rgb
    return tuple(x + (y - x) * (r - i) for x, y in zip(a, b))


#: The leaves' looks (``LeafStem.look``): the paper's green, a plant's lighter yellow-green or darker
#: blue-green (``PlantConfig.leaf_variety``), and an old leaf's red-brown or yellow (``old_leaves``); each
#: the plant atlas recoloured (``mesh.leaf_look_texture``), drawn as the texture of the same name
LEAF_LOOKS = ("plant", "plant_light", "plant_dark", "plant_old_red", "plant_old_yellow")
VARIETY_LOOKS = (1, 2)
OLD_LOOKS = (3, 4)


@dataclass(frozen=True)
class PlantConfig:
    """Distributions of the plant generator (defaults: the original implementation unless noted)."""

    ripe_count: tuple[float, float] = (4.0, 1.0)  # N(mean, std), truncated to integers >= 0
    unripe_count: tuple[float, float] = (3.0, 1.0)  # pinks
    green_count: tuple[float, float] = (3.0, 1.0)
    # -- full-grown green-white berries (ours; none in the original, whose green berries are all small): the
    # green stage's colour at white_scale (U(range), the stage ranges' scale), labelled unripe, as a field's
    # berries look for days before they turn: the commonest large pale berry of field photographs. Their
    # stages come after the others': (0, 0) draws nothing and a plant draws what it drew before.
    white_count: tuple[float, float] = (0.0, 0.0)  # N(mean, std), truncated to integers >= 0
    white_scale: tuple[float, float] = (0.45, 0.95)
    berry_radius_unit: float = 0.05  # metres: radius = scale * unit
    scale_gain: float = 0.4  # scale = gain * U(stage range) + N(0, scale_noise), floored
    scale_noise: float = 0.05
    scale_floor: float = 0.1
    stem_length: tuple[float, float] = (0.3, 0.075)  # N(mean, std) metres, times stem_gain
    stem_gain: float = 0.6
    berry_height: tuple[float, float] = (0.0, 0.01)  # U(range) metres of the lowest point above the bed (ours)
    overlap_resamples: int = 50  # berries keep centre distance >= r_i + r_j; dropped after this many tries
    leaf_stems: tuple[float, float] = (40.0, 5.0)  # N(mean, std); the canopy-density knob is the mean
    leaf_pitch: tuple[float, float] = (-5 * math.pi / 12, -3 * math.pi / 32)  # U(range); negative = upwards
    leaf_length: tuple[float, float] = (0.3, 0.075)  # N(mean, std) metres, times stem_gain
    leaflet_scale: tuple[float, float] = (0.55, 0.1)  # N(mean, std)
    leaflet_size: float = 0.11  # metres: leaflet length at scale 1 (ours: 6 cm at the mean scale)
    leaflet_yaw_noise: float = 0.1  # N(0, .) radians added to the offsets -pi/2, 0, pi/2
    crown_height: float = 0.04  # metres (ours)
    # -- flowers and buds (ours; none in the original, whose plants had none): white five-petalled flowers
    # with a yellow centre, and closed green buds, each on a stalk from the crown: the look-alikes of
    # berries in field photographs. (0, 0): none, and nothing drawn (the paper's plants are exact)
    flower_count: tuple[float, float] = (0.0, 0.0)  # N(mean, std), truncated to integers >= 0
    bud_share: float = 0.3  # share of them that are closed buds
    flower_radius: tuple[float, float] = (0.011, 0.016)  # U(range) metres, petal tips (a bud: half of it)
    flower_reach: tuple[float, float] = (0.05, 0.2)  # U(range) metres from the crown, horizontally
    flower_height: tuple[float, float] = (0.05, 0.15)  # U(range) metres above the bed
    # -- a tabletop (ours; None: every berry rests on the bed, as the original's): berries that would rest
    # farther than hang_beyond metres across the row (|y|; set it to half the scene's bed_width, the gutter)
    # hang over its edge instead, their stems bent over it, hang_length metres below its top
    hang_beyond: float | None = None
    hang_length: tuple[float, float] = (0.04, 0.2)  # U(range) metres of the berry's centre below the edge
    # -- the berries' skin (ours; off: the paper's look): the share of berries with the sunlit look (a
    # brighter orange-red, ``mesh.SUNLIT_RIPE_RGB``) and the glare of the sun on them, U(range) per plant
    # (gl only). Drawn after everything else: a plant without them draws what it drew before.
    sunlit_berries: float = 0.0
    berry_gloss: tuple[float, float] = (0.0, 0.0)
    berry_elongation: tuple[float, float] = (1.05, 1.35)  # U(range): length / width of a berry (ours)
    # -- the leaves' colour (ours; off: the paper's one green): the chance that a plant's leaves are a
    # lighter yellow-green or a darker blue-green (one of the two, evenly), and each leaf's chance of
    # being old, red-brown or yellowing (evenly): the red leaves are the berries' look-alikes of late
    # season photos. Drawn after everything else: a plant without them draws what it drew before.
    leaf_variety: float = 0.0
    old_leaves: float = 0.0
    # -- a continuous ripeness (ours; 0: each stage its one colour, the paper's): each berry's ripeness is
    # its stage's place on RIPENESS_RAMP moved by U(-spread/2, spread/2), its flesh that colour (gl only);
    # below 1, so a berry's label stays its stage's (RIPE_ABOVE). Drawn last, like the leaves' colour.
    ripeness_spread: float = 0.0
    # -- runners (ours; none in the original): stolons from the crown that arch out and run along the bed
    # to a daughter plant of two to four small leaves, as field rows have by midsummer (on a tabletop, over
    # the gutter's edge and down). Drawn last, like the leaves' colour: (0, 0) draws nothing.
    runner_count: tuple[float, float] = (0.0, 0.0)  # N(mean, std), truncated to integers >= 0
    runner_length: tuple[float, float] = (0.15, 0.45)  # U(range) metres from the crown to the daughter plant

    def __post_init__(self):
        for name in ("ripe_count", "unripe_count", "green_count", "white_count", "white_scale", "stem_length",
                     "leaf_stems", "leaf_length", "leaflet_scale", "berry_height", "leaf_pitch", "flower_count", "flower_radius",
                     "flower_reach", "flower_height", "hang_length", "berry_gloss", "berry_elongation",
                     "runner_count", "runner_length"):
            v = getattr(self, name)
            if not (isinstance(v, (tuple, list)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)):
                raise RecipeError(f"plant.{name} must be a pair of numbers, got {v!r}")
            object.__setattr__(self, name, (float(v[0]), float(v[1])))
        if isinstance(self.ripeness_spread, bool) or not (isinstance(self.ripeness_spread, (int, float))
                                                            and 0 <= self.ripeness_spread < 1):
            raise RecipeError(f"plant.ripeness_spread must be in [0, 1) stages, got {self.ripeness_spread!r}")
        for name in ("sunlit_berries", "leaf_variety", "old_leaves"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 1):
                raise RecipeError(f"plant.{name} must be a share in [0, 1], got {v!r}")
        lo, hi = self.berry_gloss
        if not 0 <= lo <= hi <= 2:
            raise RecipeError(f"plant.berry_gloss must satisfy 0 <= low <= high <= 2, got {self.berry_gloss}")
        if self.hang_beyond is not None and not (isinstance(self.hang_beyond, (int, float)) and 0 < self.hang_beyond <= 2):
            raise RecipeError(f"plant.hang_beyond must be in (0, 2] metres (or absent), got {self.hang_beyond!r}")
        for name in ("flower_radius", "flower_reach", "flower_height", "hang_length", "berry_elongation", "runner_length"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise RecipeError(f"plant.{name} must satisfy 0 < low <= high metres, got {getattr(self, name)}")
        lo, hi = self.white_scale
        if not 0 < lo <= hi <= 2:
            raise RecipeError(f"plant.white_scale must satisfy 0 < low <= high <= 2, got {self.white_scale}")
        if not (isinstance(self.bud_share, (int, float)) and 0 <= self.bud_share <= 1):
            raise RecipeError(f"plant.bud_share must be in [0, 1], got {self.bud_share!r}")
        for name in ("ripe_count", "unripe_count", "green_count", "white_count", "leaf_stems", "flower_count",
                     "runner_count"):
            m, s = getattr(self, name)
            if m < 0 or s < 0:
                raise RecipeError(f"plant.{name} must have mean >= 0 and std >= 0, got {getattr(self, name)}")
            if m > 500:
                raise RecipeError(f"plant.{name} mean must be <= 500, got {m}")
        for name in ("berry_radius_unit", "scale_gain", "scale_floor", "stem_gain", "leaflet_size", "crown_height"):
            if not getattr(self, name) > 0:
                raise RecipeError(f"plant.{name} must be > 0, got {getattr(self, name)}")
        if self.scale_noise < 0 or self.leaflet_yaw_noise < 0:
            raise RecipeError("plant.scale_noise and plant.leaflet_yaw_noise must be >= 0")
        if not (isinstance(self.overlap_resamples, int) and self.overlap_resamples >= 0):
            raise RecipeError(f"plant.overlap_resamples must be an integer >= 0, got {self.overlap_resamples!r}")
        lo, hi = self.berry_height
        if not 0 <= lo <= hi:
            raise RecipeError(f"plant.berry_height must satisfy 0 <= low <= high, got {self.berry_height}")
        lo, hi = self.leaf_pitch
        if not -math.pi / 2 <= lo <= hi <= 0:
            raise RecipeError(f"plant.leaf_pitch must satisfy -pi/2 <= low <= high <= 0, got {self.leaf_pitch}")


@dataclass(frozen=True)
class Berry:
    """One berry. ``center`` and ``radius`` are those of its bounding sphere (metres)."""

    berry_id: int
    stage: int  # index into STAGES
    center: tuple[float, float, float]
    radius: float
    orientation: tuple[float, float, float, float]  # quaternion (x, y, z, w): local -z is the tip
    stem: np.ndarray  # (M, 3) polyline from the crown to the calyx, metres
    shape: tuple[float, float]  # (elongation: length / width, shoulder: where along the axis it is widest)
    texture_variant: int  # below BERRY_LOOKS: the paper's look; above: the sunlit look (``PlantConfig.sunlit_berries``)
    gloss: float = 0.0  # the sun's white highlight on its skin (gl only; ``PlantConfig.berry_gloss``)
    ripeness: float | None = None  # on the RIPENESS_RAMP, within half a step of its stage (``ripeness_spread``)

    @property
    def tint(self) -> tuple[float, float, float]:
        """The factors (R, G, B) that turn its stage's flesh colour into that of its ``ripeness``
        (``ripeness_rgb``); (1, 1, 1) without one."""
        if self.ripeness is None:
            return (1.0, 1.0, 1.0)
        rgb, own = ripeness_rgb(self.ripeness), STAGES[self.stage].rgb
        return tuple(round(a / b, 6) for a, b in zip(rgb, own))

    @property
    def stage_info(self) -> Stage:
        return STAGES[self.stage]

    @property
    def label(self) -> str:
        return STAGES[self.stage].label


@dataclass(frozen=True)
class LeafStem:
    """A petiole from the crown and its three leaflets."""

    path: np.ndarray  # (M, 3) polyline, metres
    leaflets: tuple[tuple[float, float, float, float], ...]  # (yaw, pitch, roll, scale) per leaflet
    curl: tuple[float, ...]  # cupping of each leaflet (ours)
    look: int = 0  # index of LEAF_LOOKS: the atlas its petiole and leaflets are drawn with (0: the paper's)


@dataclass(frozen=True)
class Flower:
    """A flower (open: five white petals round a yellow centre) or a closed bud, on a stalk."""

    center: tuple[float, float, float]  # metres
    normal: tuple[float, float, float]  # the unit direction it faces
    radius: float  # metres: petal tips (a bud's sphere: half of it)
    stalk: np.ndarray  # (M, 3) polyline from the crown top to the flower, metres
    is_open: bool
    spin: float  # radians: the petals' rotation about the normal


@dataclass(frozen=True)
class Plant:
    plant_id: int
    berries: tuple[Berry, ...]
    leaf_stems: tuple[LeafStem, ...]
    crown_height: float
    dropped_berries: int = 0  # berries that could not be placed without overlap
    flowers: tuple[Flower, ...] = ()
    crowns: tuple[tuple[float, float], ...] = ((0.0, 0.0),)  # (x, y) metres of each crown (a row: several)
    runners: tuple[np.ndarray, ...] = ()  # (M, 3) polylines, metres: each runner from its crown to its daughter plant


def plant_row(plants: list[Plant], offsets: list[tuple[float, float]]) -> Plant:
    """Several plants as one, each moved by its (dx, dy) metres, in order: the first plant's id, its
    berries keep their ids, the others' berries are numbered after them (berry ids stay list indices).

    What a scene draws and annotates of one plant it draws and annotates of a row this way
    (``berrydata.bed``): every berry of every plant is a berry of the view."""
    berries, stems, flowers, crowns, runners, dropped = [], [], [], [], [], 0
    for plant, (dx, dy) in zip(plants, offsets, strict=True):
        d = np.array([dx, dy, 0.0])
        for b in plant.berries:
            berries.append(Berry(len(berries), b.stage, tuple((np.array(b.center) + d).tolist()), b.radius,
                                 b.orientation, b.stem + d, b.shape, b.texture_variant, b.gloss, b.ripeness))
        stems += [LeafStem(ls.path + d, ls.leaflets, ls.curl, ls.look) for ls in plant.leaf_stems]
        flowers += [Flower(tuple((np.array(f.center) + d).tolist()), f.normal, f.radius, f.stalk + d, f.is_open, f.spin)
                    for f in plant.flowers]
        crowns += [(cx + dx, cy + dy) for cx, cy in plant.crowns]
        runners += [r + d for r in plant.runners]
        dropped += plant.dropped_berries
    first = plants[0]
    return Plant(first.plant_id, tuple(berries), tuple(stems), first.crown_height, dropped, tuple(flowers),
                 tuple(crowns), tuple(runners))


def plant_bounds(plant: Plant, leaflet_size: float) -> tuple[np.ndarray, np.ndarray]:
    """A box (lo, hi) (3,) metres that holds every part of ``plant`` as ``mesh`` builds it: its crowns,
    stems, leaflets (each within 1.2 of its length of its petiole's end), berries (their bounding
    spheres), flowers and runners, grown by 5 mm for the tubes' radii."""
    pts = [np.array([[x, y, 0.0] for x, y in plant.crowns])]
    spheres = [(np.array([x, y, 0.5 * plant.crown_height]), 0.022 + plant.crown_height) for x, y in plant.crowns]
    for s in plant.leaf_stems:
        pts.append(s.path)
        spheres.append((s.path[-1], 1.2 * leaflet_size * max(x[3] for x in s.leaflets)))
    for b in plant.berries:
        pts.append(b.stem)
        spheres.append((np.array(b.center), 1.1 * b.radius))
    for f in plant.flowers:
        pts.append(f.stalk)
        spheres.append((np.array(f.center), 1.2 * f.radius))
    pts += list(plant.runners)
    c = np.array([c for c, _ in spheres])
    r = np.array([r for _, r in spheres])[:, None]
    p = np.vstack(pts)
    return np.minimum(p.min(0), (c - r).min(0)) - 0.005, np.maximum(p.max(0), (c + r).max(0)) + 0.005


def _count(rng: np.random.Generator, mean_std: tuple[float, float]) -> int:
    m, s = mean_std
    return max(0, int(round(rng.normal(m, s)))) if s > 0 else max(0, int(round(m)))


def _quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation matrix (3, 3) -> quaternion (x, y, z, w)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2
    y = math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2
    z = math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2
    x = math.copysign(x, R[2, 1] - R[1, 2])
    y = math.copysign(y, R[0, 2] - R[2, 0])
    z = math.copysign(z, R[1, 0] - R[0, 1])
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return (x / n, y / n, z / n, w / n)


def quat_to_matrix(q) -> np.ndarray:
    """Quaternion (x, y, z, w) -> rotation matrix (3, 3)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _cross(a, b) -> np.ndarray:
    """np.cross of two 3-vectors, bit for bit (the same products and differences), 15x faster."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@functools.lru_cache(maxsize=16)
def _bezier_weights(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, n)[:, None]
    w = ((1 - t) ** 2, 2 * (1 - t) * t, t ** 2)
    for a in w:
        a.setflags(write=False)
    return w


def _bezier(p0, p1, p2, n: int) -> np.ndarray:
    a, b, c = _bezier_weights(n)  # the same weights for every curve of n points
    return a * p0 + b * p1 + c * p2


def _berry_pose(rng, yaw: float, radius: float, dist: float, cfg: PlantConfig):
    """Centre (3,), orientation quaternion and calyx point (3,) of a berry hanging at ``yaw``."""
    # The berry's axis (calyx -> tip) leans from straight down towards the outside by a tilt
    # angle: small berries hang, large ones lie on the bed (ours, from photographs of plants).
    tilt = rng.uniform(0.35, 1.45)
    out = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    axis = -math.cos(tilt) * np.array([0.0, 0.0, 1.0]) + math.sin(tilt) * out  # tip direction
    # The lowest point of the bounding sphere rests berry_height above the bed.
    lift = rng.uniform(*cfg.berry_height)
    center = np.array([dist * math.cos(yaw), dist * math.sin(yaw), radius + lift])
    return (center, *_berry_frame(rng, center, axis, radius))


def _hanging_pose(rng, yaw: float, radius: float, dist: float, cfg: PlantConfig):
    """Centre, orientation and calyx of a berry hanging over the gutter's edge on the side of ``yaw``,
    and the point of the edge its stem bends over."""
    side = math.copysign(1.0, math.sin(yaw))
    x = dist * math.cos(yaw)
    edge = np.array([0.8 * x, side * cfg.hang_beyond, 0.0])
    center = np.array([x, side * (cfg.hang_beyond + radius + rng.uniform(0.0, 0.04)), -rng.uniform(*cfg.hang_length)])
    tilt = rng.uniform(0.0, 0.45)  # hangs nearly plumb, the tip leaning away from the gutter
    axis = -math.cos(tilt) * np.array([0.0, 0.0, 1.0]) + math.sin(tilt) * np.array([0.0, side, 0.0])
    return (center, *_berry_frame(rng, center, axis, radius), edge)


def _berry_frame(rng, center: np.ndarray, axis: np.ndarray, radius: float):
    """The orientation (quaternion) and calyx point of a berry at ``center`` whose tip points along ``axis``."""
    # Local frame: -z_local = tip direction; x_local a random roll about the axis.
    z_l = -axis
    ref = np.array([0.0, 0.0, 1.0]) if abs(z_l[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x_l = _cross(ref, z_l)
    x_l /= np.linalg.norm(x_l)
    y_l = _cross(z_l, x_l)
    roll = rng.uniform(0, 2 * math.pi)
    x_r = math.cos(roll) * x_l + math.sin(roll) * y_l
    y_r = _cross(z_l, x_r)
    R = np.stack([x_r, y_r, z_l], axis=1)
    calyx = center + 0.8 * radius * z_l
    return _quat_from_matrix(R), calyx


def generate_plant(cfg: PlantConfig, rng: np.random.Generator, plant_id: int = 0) -> Plant:
    """Sample one plant from ``cfg`` with the generator ``rng`` (the only source of randomness)."""
    crown_top = np.array([0.0, 0.0, cfg.crown_height])
    # -- berries: stage list, then placement without interpenetration
    stages: list[int] = []
    stages += [int(rng.choice(RIPE_STAGES)) for _ in range(_count(rng, cfg.ripe_count))]
    stages += [int(rng.choice(PINK_STAGES)) for _ in range(_count(rng, cfg.unripe_count))]
    stages += [GREEN_STAGES[0] for _ in range(_count(rng, cfg.green_count))]
    sizes = [STAGES[st].scale_range for st in stages]
    white = _count(rng, cfg.white_count)
    stages += [GREEN_STAGES[0]] * white
    sizes += [cfg.white_scale] * white
    berries: list[Berry] = []
    placed_c: list[np.ndarray] = []
    placed_r: list[float] = []
    dropped = 0
    for stage, (lo, hi) in zip(stages, sizes):
        scale = max(cfg.scale_floor, cfg.scale_gain * rng.uniform(lo, hi) + rng.normal(0.0, cfg.scale_noise))
        radius = scale * cfg.berry_radius_unit
        ok = False
        for _ in range(cfg.overlap_resamples + 1):
            yaw = rng.uniform(-math.pi, math.pi)
            length = max(0.05, cfg.stem_gain * rng.normal(*cfg.stem_length))
            dist = max(0.04, length)
            center, quat, calyx = _berry_pose(rng, yaw, radius, dist, cfg)
            edge = None
            if cfg.hang_beyond is not None and abs(dist * math.sin(yaw)) > cfg.hang_beyond:
                center, quat, calyx, edge = _hanging_pose(rng, yaw, radius, dist, cfg)
            if all(np.linalg.norm(center - c) >= radius + r for c, r in zip(placed_c, placed_r)):
                ok = True
                break
        if not ok:
            dropped += 1
            continue
        # Stem: a quadratic arc from the crown top, up and out, down to the calyx.
        peak = crown_top + 0.5 * (calyx - crown_top)
        peak[2] = max(crown_top[2], calyx[2]) + rng.uniform(0.02, 0.06)
        stem = _bezier(crown_top, peak, calyx, 7)
        if edge is not None:  # over the gutter's edge, then down to the calyx
            over = edge + np.array([0.0, 0.0, 0.006])
            up = 0.5 * (crown_top + over)
            up[2] = max(crown_top[2], over[2]) + peak[2] - max(crown_top[2], calyx[2])
            down = over + np.array([0.0, 0.5 * (calyx[1] - over[1]), 0.0])
            stem = np.vstack([_bezier(crown_top, up, over, 5), _bezier(over, down, calyx, 5)[1:]])
        shape = (rng.uniform(*cfg.berry_elongation), rng.uniform(0.26, 0.38))
        berries.append(Berry(len(berries), stage, tuple(center.tolist()), float(radius), quat, stem, shape,
                             int(rng.integers(0, BERRY_LOOKS))))
        placed_c.append(center)
        placed_r.append(radius)
    # -- leaf stems
    leaf_stems: list[LeafStem] = []
    for _ in range(_count(rng, cfg.leaf_stems)):
        yaw = rng.uniform(-math.pi, math.pi)
        elev = -rng.uniform(*cfg.leaf_pitch)  # radians above horizontal
        length = max(0.04, cfg.stem_gain * rng.normal(*cfg.leaf_length))
        d = np.array([math.cos(yaw) * math.cos(elev), math.sin(yaw) * math.cos(elev), math.sin(elev)])
        end = crown_top + length * d
        # Petioles arch: the control point is raised, the tip droops slightly (ours).
        ctrl = crown_top + 0.55 * length * d + np.array([0.0, 0.0, 0.12 * length])
        path = _bezier(crown_top, ctrl, end, 6)
        tangent = path[-1] - path[-2]
        head_yaw = math.atan2(tangent[1], tangent[0])
        leaflets = []
        for off in (-math.pi / 2, 0.0, math.pi / 2):
            s = max(0.2, rng.normal(*cfg.leaflet_scale))
            leaflets.append((head_yaw + off + rng.normal(0.0, cfg.leaflet_yaw_noise),
                             rng.uniform(-0.35, 0.25),  # pitch of the blade: mostly near horizontal (ours)
                             rng.uniform(-0.3, 0.3),  # roll (ours)
                             s))
        curl = tuple(float(rng.uniform(0.1, 0.5)) for _ in leaflets)
        leaf_stems.append(LeafStem(path, tuple(leaflets), curl))
    # -- flowers and buds, drawn last (a plant without them draws exactly what it drew before they existed)
    flowers: list[Flower] = []
    for _ in range(_count(rng, cfg.flower_count)):
        yaw, reach = rng.uniform(-math.pi, math.pi), rng.uniform(*cfg.flower_reach)
        center = np.array([reach * math.cos(yaw), reach * math.sin(yaw), rng.uniform(*cfg.flower_height)])
        tilt, turn = rng.uniform(0.0, 0.7), rng.uniform(-math.pi, math.pi)  # faces the sky, leaning (ours)
        normal = np.array([math.sin(tilt) * math.cos(turn), math.sin(tilt) * math.sin(turn), math.cos(tilt)])
        peak = crown_top + 0.5 * (center - crown_top)
        peak[2] = max(crown_top[2], center[2]) + rng.uniform(0.0, 0.03)
        is_open = bool(rng.random() >= cfg.bud_share)
        radius = rng.uniform(*cfg.flower_radius) * (1.0 if is_open else 0.5)
        flowers.append(Flower(tuple(center.tolist()), tuple(normal.tolist()), float(radius),
                              _bezier(crown_top, peak, center, 6), is_open, float(rng.uniform(0, 2 * math.pi))))
    # -- the berries' skin, drawn last
    if cfg.sunlit_berries > 0 or cfg.berry_gloss != (0.0, 0.0):
        gloss = float(rng.uniform(*cfg.berry_gloss))
        berries = [dataclasses.replace(b, gloss=gloss, texture_variant=b.texture_variant + BERRY_LOOKS * bool(rng.random() < cfg.sunlit_berries))
                   for b in berries]
    # -- the leaves' colour, drawn last
    base = 0
    if cfg.leaf_variety > 0 or cfg.old_leaves > 0:
        base = int(rng.choice(VARIETY_LOOKS)) if rng.random() < cfg.leaf_variety else 0
        looks = [int(rng.choice(OLD_LOOKS)) if rng.random() < cfg.old_leaves else base for _ in leaf_stems]
        leaf_stems = [dataclasses.replace(ls, look=k) for ls, k in zip(leaf_stems, looks)]
    # -- the berries' continuous ripeness, drawn last
    if cfg.ripeness_spread > 0:
        half = cfg.ripeness_spread / 2
        top = len(RIPENESS_RAMP) - 1.0
        berries = [dataclasses.replace(b, ripeness=min(max(round(RIPENESS_RAMP.index(STAGES[b.stage].name)
                                                                 + float(rng.uniform(-half, half)), 6), 0.0), top))
                   for b in berries]
    # -- runners and their daughter plants, drawn last
    runners = []
    for _ in range(_count(rng, cfg.runner_count)):
        path, leaves = _runner(rng, cfg, base)
        runners.append(path)
        leaf_stems = [*leaf_stems, *leaves]
    return Plant(plant_id, tuple(berries), tuple(leaf_stems), cfg.crown_height, dropped, tuple(flowers),
                 runners=tuple(runners))


def _runner(rng: np.random.Generator, cfg: PlantConfig, look: int) -> tuple[np.ndarray, list[LeafStem]]:
    """One runner (a (9, 3) polyline from the crown) and its daughter plant's leaves (of ``look``): it
    rises from the crown's side, arches 2-6 cm high, touches the bed a third of the way out and lies
    on it to its node, bending a little on the way; beyond a tabletop's edge (``hang_beyond``) it falls
    over the edge."""
    yaw, length = rng.uniform(-math.pi, math.pi), rng.uniform(*cfg.runner_length)
    bend = rng.uniform(-0.35, 0.35)
    out = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    start = np.array([0.0, 0.0, 0.5 * cfg.crown_height]) + 0.015 * out
    touch = start + 0.35 * length * out
    touch[2] = 0.003
    ctrl = 0.5 * (start + touch)
    ctrl[2] = rng.uniform(0.02, 0.06)
    t = np.linspace(0.0, 1.0, 4)[1:, None]
    turn = np.array([math.cos(yaw + bend), math.sin(yaw + bend), 0.0])
    lie = touch + t * 0.65 * length * (0.5 * (out + turn))  # along the bed, turning by ``bend``
    lie[:, 2] = 0.003
    path = np.vstack([_bezier(start, ctrl, touch, 6), lie])
    if cfg.hang_beyond is not None:  # over the gutter's edge: down at twice the distance past it
        past = np.abs(path[:, 1]) - cfg.hang_beyond
        path[:, 2] = np.where(past > 0, path[:, 2] - 2.0 * past, path[:, 2])
    node = path[-1]
    leaves = []
    for _ in range(int(rng.integers(2, 5))):
        lyaw, elev, plen = rng.uniform(-math.pi, math.pi), rng.uniform(0.6, 1.2), rng.uniform(0.02, 0.05)
        d = np.array([math.cos(lyaw) * math.cos(elev), math.sin(lyaw) * math.cos(elev), math.sin(elev)])
        ctrl = node + 0.55 * plen * d + np.array([0.0, 0.0, 0.12 * plen])
        stem = _bezier(node, ctrl, node + plen * d, 6)
        tangent = stem[-1] - stem[-2]
        head = math.atan2(tangent[1], tangent[0])
        leaflets = tuple((head + off + rng.normal(0.0, cfg.leaflet_yaw_noise), rng.uniform(-0.35, 0.25),
                          rng.uniform(-0.3, 0.3), rng.uniform(0.18, 0.32)) for off in (-math.pi / 2, 0.0, math.pi / 2))
        leaves.append(LeafStem(stem, leaflets, tuple(float(rng.uniform(0.1, 0.5)) for _ in leaflets), look))
    return path, leaves
