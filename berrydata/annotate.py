"""Annotation: project each berry's bounding sphere to a box and decide whether it is occluded.

Two occlusion measures are computed for every berry in frame and stored on every annotation:

* ``hue_fraction`` -- the paper's heuristic: the fraction of pixels inside the berry's projected
  sphere whose HSV hue and saturation lie in the range of its stage (``HUE_RANGES``);
* the box is that of the bounding sphere's projection, exact under perspective, cut to the image
  (``image_sphere_boxes``);
* ``visible_fraction`` -- exact visibility: the berry's pixels in the segmentation mask divided by
  the pixels of its unoccluded silhouette (its mesh triangles projected and rasterised here).

The recipe chooses which one filters (``filter = "visible"`` by default, or ``"hue"`` as the
paper) and the threshold. Boxes are ``(N, 4) xyxy`` continuous pixels (see ``camera``).

``annotate_view`` gives whole annotations (``BerryAnnotation``); ``berry_visibility`` gives only the
exact visibility (``BerryVisibility``, for berryrl's truth oracle). Both measure it in one place
(the window, visible mask and silhouette of each berry in frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from pycocotools import mask as mask_utils

from .camera import Camera
from .errors import RecipeError
from .plant import STAGES, Berry, Plant

__all__ = [
    "AnnotateConfig",
    "HUE_RANGES",
    "BerryAnnotation",
    "BerryVisibility",
    "sphere_boxes",
    "image_sphere_boxes",
    "berry_visibility",
    "sphere_outlines",
    "sphere_disc_mask",
    "silhouette_mask",
    "rasterize_triangles",
    "hue_fraction",
    "annotate_view",
    "encode_rle",
    "encode_rle_window",
]

#: HSV ranges per stage: (hue_low_deg, hue_high_deg, sat_low, sat_high, value_low), hue as
#: degrees in [0, 360) where low > high wraps through 0, saturation and value in [0, 1].
#: How: ``berrydata calibrate-hue --plants 40`` renders 40 plants of the demo recipe at 10 views
#: each (2333 berries in frame), takes the pixels of berries with visible_fraction >= 0.95 less
#: calyx and achenes, and reports the 5th-95th percentiles of hue (circular, about the stage's
#: flesh hue) and saturation widened by 3 deg and 0.03, and the 2nd percentile of value less 0.05
#: (see ``berrydata.calibrate``); these are its figures (pybullet 3.2.7 TinyRenderer, shadows on).
HUE_RANGES: dict[str, tuple[float, float, float, float, float]] = {
    "red_1": (1.0, 13.0, 0.57, 0.72, 0.20),
    "red_2": (359.0, 11.0, 0.76, 0.93, 0.18),
    "pink_1": (1.0, 31.0, 0.17, 0.32, 0.27),
    "pink_2": (1.0, 27.0, 0.20, 0.38, 0.26),
    "pink_3": (3.0, 25.0, 0.23, 0.44, 0.26),
    "pink_4": (3.0, 23.0, 0.27, 0.51, 0.25),
    "green": (57.0, 89.0, 0.13, 0.28, 0.25),
}


@dataclass(frozen=True)
class AnnotateConfig:
    """Which berries become boxes. Defaults are ours (the paper gives no numbers)."""

    filter: str = "visible"  # "visible" (exact, default) or "hue" (the paper's heuristic)
    min_visible: float = 0.5  # keep if visible_fraction >= this
    min_hue: float = 0.18  # keep if hue_fraction >= this (filter = "hue"); F1-best against min_visible 0.5, by calibrate-hue
    rejected: str = "ignore"  # "ignore": iscrowd = 1 ignore regions; "drop": left out
    bbox: str = "sphere"  # "sphere": the bounding sphere's box (Algorithm 1); "visible": tight visible box; "amodal": the whole berry's
    min_visible_pixels: int = 1  # berries with fewer visible pixels are not in the image: left out (0 keeps hidden ones, rejected)

    def __post_init__(self):
        if self.filter not in ("visible", "hue"):
            raise RecipeError(f"annotate.filter must be 'visible' or 'hue', got {self.filter!r}")
        if self.rejected not in ("ignore", "drop"):
            raise RecipeError(f"annotate.rejected must be 'ignore' or 'drop', got {self.rejected!r}")
        if self.bbox not in ("sphere", "visible", "amodal"):
            raise RecipeError(f"annotate.bbox must be 'sphere', 'visible' or 'amodal', got {self.bbox!r}")
        for name in ("min_visible", "min_hue"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise RecipeError(f"annotate.{name} must be a fraction in [0, 1], got {v!r}")
        if isinstance(self.min_visible_pixels, bool) or not (isinstance(self.min_visible_pixels, int) and self.min_visible_pixels >= 0):
            raise RecipeError(f"annotate.min_visible_pixels must be an integer >= 0, got {self.min_visible_pixels!r}")


@dataclass
class BerryAnnotation:
    """One berry seen in one view. Boxes xyxy pixels, clipped to the image."""

    berry_id: int
    stage: str
    category_id: int
    bbox_sphere: tuple[float, float, float, float]
    bbox_visible: tuple[float, float, float, float] | None
    visible_fraction: float
    hue_fraction: float
    visible_pixels: int
    silhouette_pixels: int
    segmentation: dict  # COCO RLE of the visible mask, counts as str
    keep: bool
    bbox_amodal: tuple[float, float, float, float] | None = None  # its unoccluded silhouette's tight box; None without one


def sphere_boxes(centers: np.ndarray, radii: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact perspective boxes of spheres.

    centers: (N, 3) camera-frame metres; radii: (N,) metres; K: (3, 3).
    Returns boxes (N, 4) xyxy pixels (unclipped) and valid (N,) bool, False where the sphere is not
    entirely in front of the camera (z <= r), for which the box is undefined (NaN).

    For each image axis the extremes are the planes through the camera centre containing the other
    image axis and tangent to the sphere: with t = x/z on the tangent plane,
    (z^2 - r^2) t^2 - 2 x z t + (x^2 - r^2) = 0.
    """
    C = np.asarray(centers, float).reshape(-1, 3)
    r = np.asarray(radii, float).reshape(-1)
    z = C[:, 2]
    valid = z > r
    den = np.where(valid, z * z - r * r, np.nan)
    out = np.full((len(C), 4), np.nan)
    for axis, (f, c) in enumerate(((K[0, 0], K[0, 2]), (K[1, 1], K[1, 2]))):
        x = C[:, axis]
        disc = np.sqrt(np.maximum(x * x + z * z - r * r, 0.0))
        t_lo = (x * z - r * disc) / den
        t_hi = (x * z + r * disc) / den
        out[:, axis] = f * t_lo + c
        out[:, axis + 2] = f * t_hi + c
    return out, valid


def sphere_outlines(centers: np.ndarray, radii: np.ndarray, K: np.ndarray, n: int = 360) -> np.ndarray:
    """Outlines of projected spheres: (N, n, 2) pixel points on each ellipse, exact up to sampling.

    The rays tangent to a sphere form a cone about the centre's direction with half-angle
    asin(r / |C|); each ray of the cone is projected. Spheres must be in front of the camera and
    their cone must not reach the camera plane (rows of NaN otherwise).
    """
    C = np.asarray(centers, float).reshape(-1, 3)
    r = np.asarray(radii, float).reshape(-1)
    dist = np.linalg.norm(C, axis=1)
    c_hat = C / dist[:, None]
    ref = np.where(np.abs(c_hat[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    e1 = np.cross(c_hat, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(c_hat, e1)
    alpha = np.arcsin(np.clip(r / dist, 0, 1))
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    d = (np.cos(alpha)[:, None, None] * c_hat[:, None, :]
         + np.sin(alpha)[:, None, None] * (np.cos(t)[None, :, None] * e1[:, None, :] + np.sin(t)[None, :, None] * e2[:, None, :]))
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K[0, 0] * d[..., 0] / d[..., 2] + K[0, 2], K[1, 1] * d[..., 1] / d[..., 2] + K[1, 2]], -1)
    bad = (d[..., 2] <= 1e-9).any(1) | (dist <= r)
    uv[bad] = np.nan
    return uv


def _band_extent(a: np.ndarray, b: np.ndarray, lo: float, hi: float) -> tuple[float, float] | None:
    """Extent in ``a`` of a closed convex outline (points (a, b)) cut to the band lo <= b <= hi."""
    inside = (b >= lo) & (b <= hi)
    cand = [a[inside]]
    a2, b2 = np.roll(a, -1), np.roll(b, -1)
    for line in (lo, hi):
        cross = (b - line) * (b2 - line) < 0
        if cross.any():
            s = (line - b[cross]) / (b2[cross] - b[cross])
            cand.append(a[cross] + s * (a2[cross] - a[cross]))
    cand = np.concatenate(cand)
    if cand.size == 0:
        return None
    return float(cand.min()), float(cand.max())


def image_sphere_boxes(centers: np.ndarray, radii: np.ndarray, K: np.ndarray, width: int, height: int):
    """Boxes of the projected spheres cut to the image: (N, 4) xyxy pixels and in_frame (N,) bool.

    A sphere crossing the image border gets the box of the part of its disc inside the image (not
    the full box clipped, which is too tall or too wide there). Inside the image the box is the
    exact tangent-plane box of ``sphere_boxes``. Spheres behind the camera or outside the frame
    have in_frame False.
    """
    boxes, valid = sphere_boxes(centers, radii, K)
    out = np.full_like(boxes, np.nan)
    in_frame = np.zeros(len(boxes), bool)
    inside = valid & (boxes[:, 0] >= 0) & (boxes[:, 1] >= 0) & (boxes[:, 2] <= width) & (boxes[:, 3] <= height)
    out[inside] = boxes[inside]
    in_frame[inside] = True
    touching = valid & ~inside & (boxes[:, 2] > 0) & (boxes[:, 0] < width) & (boxes[:, 3] > 0) & (boxes[:, 1] < height)
    if touching.any():
        idx = np.nonzero(touching)[0]
        outlines = sphere_outlines(np.asarray(centers, float).reshape(-1, 3)[idx], np.asarray(radii, float).reshape(-1)[idx], K)
        for i, poly in zip(idx, outlines):
            if np.isnan(poly).any():
                continue
            xs = _band_extent(poly[:, 0], poly[:, 1], 0.0, float(height))
            ys = _band_extent(poly[:, 1], poly[:, 0], 0.0, float(width))
            if xs is None or ys is None or xs[0] >= width or xs[1] <= 0 or ys[0] >= height or ys[1] <= 0:
                continue
            out[i] = [max(0.0, xs[0]), max(0.0, ys[0]), min(float(width), xs[1]), min(float(height), ys[1])]
            in_frame[i] = True
    return out, in_frame


def _pixel_window(box, width, height):
    """Integer pixel window (c0, r0, c1, r1) covering the continuous box, inside the image."""
    c0 = max(0, int(math.floor(box[0])))
    r0 = max(0, int(math.floor(box[1])))
    c1 = min(width, int(math.ceil(box[2])))
    r1 = min(height, int(math.ceil(box[3])))
    return c0, r0, c1, r1


def sphere_disc_mask(center_cam: np.ndarray, radius: float, K: np.ndarray, window) -> np.ndarray:
    """Pixels of ``window`` (c0, r0, c1, r1) whose centre ray meets the sphere: (r1-r0, c1-c0) bool."""
    c0, r0, c1, r1 = window
    u = np.arange(c0, c1) + 0.5
    v = np.arange(r0, r1) + 0.5
    dx = (u - K[0, 2]) / K[0, 0]
    dy = (v - K[1, 2]) / K[1, 1]
    DX, DY = np.meshgrid(dx, dy)
    n2 = DX * DX + DY * DY + 1.0
    C = np.asarray(center_cam, float)
    dot = C[0] * DX + C[1] * DY + C[2]
    return (C @ C) - dot * dot / n2 <= radius * radius


def rasterize_triangles(tri: np.ndarray, window) -> np.ndarray:
    """Pixels of ``window`` (c0, r0, c1, r1) whose centre lies in any of the triangles.

    tri: (T, 3, 2) pixel coordinates (either winding). Returns (r1-r0, c1-c0) bool. The pixel-centre
    rule is the renderer's, so this is the silhouette pybullet would draw, without its cracks.
    Vectorised over every (triangle, pixel of its box) pair.
    """
    c0, r0, c1, r1 = window
    h, w = r1 - r0, c1 - c0
    out = np.zeros((max(h, 0), max(w, 0)), bool)
    if h <= 0 or w <= 0 or len(tri) == 0:
        return out
    t = np.asarray(tri, float) - np.array([c0, r0], float)
    lo = np.ceil(t.min(1) - 0.5).astype(np.int64)  # first pixel whose centre is >= the minimum
    hi = np.floor(t.max(1) - 0.5).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, np.array([w - 1, h - 1]))
    nx = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    ny = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    n = nx * ny
    keep = n > 0
    if not keep.any():
        return out
    t, lo, nx, n = t[keep], lo[keep], nx[keep], n[keep]
    ti = np.repeat(np.arange(len(t)), n)
    start = np.cumsum(n) - n
    k = np.arange(n.sum()) - np.repeat(start, n)
    px = lo[ti, 0] + k % nx[ti]
    py = lo[ti, 1] + k // nx[ti]
    cx, cy = px + 0.5, py + 0.5
    a, b, c = t[ti, 0], t[ti, 1], t[ti, 2]

    def edge(p, q):
        return (q[:, 0] - p[:, 0]) * (cy - p[:, 1]) - (q[:, 1] - p[:, 1]) * (cx - p[:, 0])

    e0, e1, e2 = edge(a, b), edge(b, c), edge(c, a)
    inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
    out[py[inside], px[inside]] = True
    return out


def silhouette_mask(vertices_world: np.ndarray, faces: np.ndarray, camera: Camera, window,
                    closed: bool = False) -> np.ndarray:
    """The unoccluded silhouette of a mesh inside ``window``: (r1-r0, c1-c0) bool.

    Every triangle is projected and rasterised with the pixel-centre rule (``rasterize_triangles``):
    the union of a closed mesh's projected triangles is its silhouette, whatever their winding.
    Vertices (V, 3) world metres, faces (F, 3); triangles reaching behind the near plane are skipped.

    ``closed``: the mesh is a closed surface, or sheets with a face of each winding (a berry: its flesh
    and its calyx drawn from both sides). Then a ray through the silhouette enters it through a face of
    one image winding and leaves through one of the other, so the faces of one winding (and the
    edge-on ones) alone have the same union: half the triangles, the same mask (tested). Not where a
    face reaches behind the near plane.
    """
    uv, z = camera.project(vertices_world)
    ok = (z[faces] > camera.config.near).all(1)
    tri = uv[faces[ok]]
    if closed and ok.all():
        d1, d2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        tri = tri[d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] >= 0.0]
    return rasterize_triangles(tri, window)


def _hsv_in_range(hsv: np.ndarray, rng_: tuple[float, float, float, float, float]) -> np.ndarray:
    """hsv: (..., 3) OpenCV uint8 HSV (H in [0, 180)); returns bool (...)."""
    h = hsv[..., 0].astype(np.float32) * 2.0
    s = hsv[..., 1].astype(np.float32) / 255.0
    v = hsv[..., 2].astype(np.float32) / 255.0
    lo, hi, s_lo, s_hi, v_lo = rng_
    in_h = (h >= lo) & (h <= hi) if lo <= hi else (h >= lo) | (h <= hi)
    return in_h & (s >= s_lo) & (s <= s_hi) & (v >= v_lo)


def hue_fraction(hsv: np.ndarray, disc: np.ndarray, window, stage: str, ranges: dict | None = None) -> float:
    """Fraction of the disc's pixels whose hue and saturation lie in the stage's range (``HUE_RANGES``)."""
    c0, r0, c1, r1 = window
    n = int(disc.sum())
    if n == 0:
        return 0.0
    ok = _hsv_in_range(hsv[r0:r1, c0:c1], (ranges or HUE_RANGES)[stage]) & disc
    return float(ok.sum()) / n


def encode_rle(mask: np.ndarray) -> dict:
    """COCO RLE of a (H, W) bool mask, counts as str (JSON-ready)."""
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    rle["counts"] = rle["counts"].decode("ascii")
    return rle


def encode_rle_window(part: np.ndarray, window, width: int, height: int) -> dict:
    """``encode_rle`` of a (height, width) mask that is ``part`` inside ``window`` (c0, r0, c1, r1) and
    empty elsewhere, from the window's pixels alone (the same dict, tested; a berry's window is ~1 % of
    the image). COCO's runs go down the columns, starting with the empty run."""
    c0, r0, _, _ = window
    xs, ys = np.nonzero(part.T)  # down each column of the window, column after column
    flat = (c0 + xs.astype(np.int64)) * height + (r0 + ys)
    total = width * height
    if len(flat) == 0:
        counts = [total]
    else:
        breaks = np.flatnonzero(np.diff(flat) > 1)
        starts = np.concatenate([flat[:1], flat[breaks + 1]])
        ends = np.concatenate([flat[breaks], flat[-1:]]) + 1  # one past each run of set pixels
        gaps = starts - np.concatenate([[0], ends[:-1]])
        counts = np.stack([gaps, ends - starts], 1).ravel().tolist()
        if ends[-1] < total:
            counts.append(int(total - ends[-1]))
    rle = mask_utils.frPyObjects({"counts": counts, "size": [height, width]}, height, width)
    return {"size": [int(v) for v in rle["size"]], "counts": rle["counts"].decode("ascii")}


class BerryVisibility(NamedTuple):
    """Exact visibility of one berry in one view (``berry_visibility``)."""

    berry_id: int
    visible_fraction: float  # as ``BerryAnnotation.visible_fraction``
    visible_pixels: int
    bbox_visible: tuple[float, float, float, float]  # xyxy pixels of its visible pixels


@dataclass(frozen=True)
class _Measured:
    """A berry in frame with its exact visibility: what ``annotate_view`` and ``berry_visibility`` share."""

    berry: Berry
    center_cam: np.ndarray  # (3,) camera frame, metres
    bbox_sphere: tuple[float, float, float, float]  # ``image_sphere_boxes``
    window: tuple[int, int, int, int]  # (c0, r0, c1, r1) pixels covering bbox_sphere
    visible: np.ndarray  # (r1-r0, c1-c0) bool: the berry's pixels of berry_mask in the window
    visible_pixels: int
    silhouette_pixels: int  # of its unoccluded silhouette (``silhouette_mask``)
    visible_fraction: float  # visible / silhouette pixels, at most 1 (1 with visible pixels but no silhouette)
    bbox_visible: tuple[float, float, float, float] | None  # None without visible pixels
    bbox_amodal: tuple[float, float, float, float] | None  # the silhouette's tight box in the image; None without one


def _tight_box(mask: np.ndarray, window) -> tuple[float, float, float, float] | None:
    """xyxy pixels of the True pixels of ``mask`` (the window (c0, r0, c1, r1)'s), None where there are none."""
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return None
    c0, r0 = window[0], window[1]
    return float(c0 + xs.min()), float(r0 + ys.min()), float(c0 + xs.max() + 1), float(r0 + ys.max() + 1)


def _measure_berries(berries: list[Berry], camera: Camera, berry_mask: np.ndarray, berry_meshes: dict,
                     min_pixels: int) -> list[_Measured]:
    """Exact visibility of ``berries`` in one rendered view: those in frame with >= ``min_pixels`` visible pixels.

    berry_mask: (H, W) int32 berry id per pixel (-1 elsewhere); berry_meshes: berry id -> trimesh in
    world metres. Berries behind the camera or entirely outside the frame are left out.
    """
    if not berries:
        return []
    W, H = camera.size
    cam_c = camera.to_camera(np.array([b.center for b in berries]))
    boxes, in_frame = image_sphere_boxes(cam_c, np.array([b.radius for b in berries]), camera.K, W, H)
    out = []
    for i, berry in enumerate(berries):
        if not in_frame[i]:
            continue  # behind the camera or entirely outside the frame
        window = _pixel_window(boxes[i], W, H)
        c0, r0, c1, r1 = window
        vis = berry_mask[r0:r1, c0:c1] == berry.berry_id
        n_vis = int(vis.sum())
        if n_vis < min_pixels:
            continue
        m = berry_meshes[berry.berry_id]
        sil = silhouette_mask(m.vertices, m.faces, camera, window, closed=True)  # a berry: closed
        n_sil = int(sil.sum())
        out.append(_Measured(
            berry=berry,
            center_cam=cam_c[i],
            bbox_sphere=tuple(float(x) for x in boxes[i]),
            window=window,
            visible=vis,
            visible_pixels=n_vis,
            silhouette_pixels=n_sil,
            visible_fraction=float(min(1.0, n_vis / n_sil) if n_sil else float(n_vis > 0)),
            bbox_visible=_tight_box(vis, window),
            bbox_amodal=_tight_box(sil, window),
        ))
    return out


def berry_visibility(plant: Plant, camera: Camera, berry_mask: np.ndarray, berry_meshes: dict,
                     category_id: int | None = None) -> list[BerryVisibility]:
    """Exact visibility of the berries in one rendered view, without the rest of the annotation.

    berry_mask: (H, W) int32 berry id per pixel (-1 elsewhere); berry_meshes: berry id -> trimesh in
    world metres; ``category_id`` keeps only berries of that category (None: all).
    Returns a ``BerryVisibility`` for every berry in frame with at least one visible pixel, in berry
    order; ``visible_fraction`` is ``annotate_view``'s.
    """
    berries = [b for b in plant.berries if category_id is None or STAGES[b.stage].category_id == category_id]
    return [BerryVisibility(m.berry.berry_id, m.visible_fraction, m.visible_pixels, m.bbox_visible)
            for m in _measure_berries(berries, camera, berry_mask, berry_meshes, min_pixels=1)]


def annotate_view(plant: Plant, camera: Camera, rgb: np.ndarray, berry_mask: np.ndarray,
                  berry_meshes: dict, config: AnnotateConfig) -> list[BerryAnnotation]:
    """Algorithm 1's inner loop for one image: every berry in frame, with its keep decision.

    rgb: (H, W, 3) uint8; berry_mask: (H, W) int32 berry id per pixel (-1 elsewhere);
    berry_meshes: berry id -> trimesh in world metres. Berries behind the camera, entirely outside
    the frame, or with fewer than ``min_visible_pixels`` visible pixels are left out.
    """
    if not plant.berries:
        return []
    W, H = camera.size
    K = camera.K
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    out: list[BerryAnnotation] = []
    for m in _measure_berries(plant.berries, camera, berry_mask, berry_meshes, config.min_visible_pixels):
        c0, r0, c1, r1 = m.window
        disc = sphere_disc_mask(m.center_cam, m.berry.radius, K, m.window)
        stage = STAGES[m.berry.stage]
        hue_frac = hue_fraction(hsv, disc, m.window, stage.name)
        keep = m.visible_pixels > 0 and (m.visible_fraction >= config.min_visible if config.filter == "visible"
                                         else hue_frac >= config.min_hue)
        out.append(BerryAnnotation(
            berry_id=m.berry.berry_id,
            stage=stage.name,
            category_id=stage.category_id,
            bbox_sphere=m.bbox_sphere,
            bbox_visible=m.bbox_visible,
            visible_fraction=m.visible_fraction,
            hue_fraction=float(hue_frac),
            visible_pixels=m.visible_pixels,
            silhouette_pixels=m.silhouette_pixels,
            segmentation=encode_rle_window(m.visible, m.window, W, H),
            keep=bool(keep),
            bbox_amodal=m.bbox_amodal,
        ))
    return out
