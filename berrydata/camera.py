"""Geometry: the hemisphere, the workspace J, camera poses, intrinsics and projections.

This module is the single home of berry's geometry. Conventions:

* World frame: metres, z up, plant crown at the origin, bed surface at z = 0.
* Hemisphere: radius ``r`` (0.35 m, the original implementation), centred on ``target``.
  A viewpoint is ``j = (theta, phi)`` in radians, ``phi = 0`` straight above the plant::

      x = r sin(phi) cos(theta),  y = r sin(phi) sin(theta),  z = r cos(phi)

* Camera frame (as OpenCV): x right, y down, z forward (optical axis towards ``target``).
  The image x axis follows +theta (``e_theta``) and the image y axis (down) follows +phi
  (``e_phi``), so "image right" = increasing theta and "image down" = increasing phi; this is
  well defined at ``phi = 0`` too.
* Pixels: continuous coordinates, pixel ``(col, row)`` covers ``[col, col + 1) x [row, row + 1)``,
  so the optical centre of a W x H image is ``(W/2, H/2)``. Boxes are ``xyxy`` in these units.
* pybullet / OpenGL matrices are derived from ``K`` and ``world_to_camera`` here and nowhere else.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import RecipeError, recipe_range

__all__ = [
    "CameraConfig",
    "Workspace",
    "Camera",
    "hemisphere_position",
    "intrinsics",
    "frustum_box",
    "sun_swept_box",
    "boxes_meet",
    "frustum_meets",
]


def hemisphere_position(theta: float, phi: float, radius: float, target=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World position (3,) metres of viewpoint (theta, phi) radians on the hemisphere."""
    st = math.sin(phi)
    return np.asarray(target, dtype=float) + radius * np.array(
        [st * math.cos(theta), st * math.sin(theta), math.cos(phi)]
    )


def intrinsics(width: int, height: int, fov_deg: float, aspect: float = 1.0) -> np.ndarray:
    """Pinhole intrinsics K (3, 3) in pixels for a horizontal field of view ``fov_deg`` degrees.

    Optical centre at the image centre: fx = (W/2) / tan(fov/2), fy = aspect * fx (square pixels at
    aspect 1). For 800 px and 80 deg this gives 476.7 px (the original implementation).
    """
    f = (width / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, aspect * f, height / 2.0], [0.0, 0.0, 1.0]])



# -- boxes in the world: what a view can see, and what can shadow it (the gl renderer draws and the bed
# places by them) -------------------------------------------------------------------------------
_CUBE_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]


def frustum_box(mvp: np.ndarray, z_low: float, z_high: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The bounding box (lo, hi) of what the frustum of ``mvp`` (world -> clip) holds between heights
    ``z_low`` and ``z_high`` (the world's): exact for that convex solid (its corners are the frustum's
    corners between the heights and the frustum edges' crossings of them). None: nothing in reach."""
    corners = np.array([[x, y, z, 1.0] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) @ np.linalg.inv(mvp).T
    c = corners[:, :3] / corners[:, 3:]
    pts = [p for p in c if z_low <= p[2] <= z_high]
    for a, b in _CUBE_EDGES:
        for z in (z_low, z_high):
            da, db = c[a, 2] - z, c[b, 2] - z
            if da * db < 0:
                pts.append(c[a] + (c[b] - c[a]) * (da / (da - db)))
    if not pts:
        return None
    p = np.array(pts)
    return p.min(0), p.max(0)


def sun_swept_box(view_box, direction, z_high: float, margin: float):
    """The box that holds every point from which a sun ray reaches ``view_box`` below ``z_high``: the
    view's box swept towards the sun (``direction``) to that height, grown by ``margin`` (the shadow
    map's texels). None (every caster) for a view of nothing or a sun at the horizon."""
    if view_box is None:
        return None
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    if d[2] <= 1e-3:
        return None
    lo, hi = view_box
    shift = d * max(0.0, (z_high - lo[2]) / d[2])
    return np.minimum(lo, lo + shift) - margin, np.maximum(hi, hi + shift) + margin


def frustum_meets(mvp: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Which of the boxes ``lo``, ``hi`` (P, 3) may meet the frustum of ``mvp`` (world -> clip): (P,)
    bool, False only for a box whose eight corners all lie outside one of the frustum's six planes (so
    a box it clears is certainly out of view; one it keeps may graze a corner's outside)."""
    lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
    corners = np.stack([np.where([[x, y, z]], hi[:, None], lo[:, None])[:, 0]
                        for x in (0, 1) for y in (0, 1) for z in (0, 1)], 1)  # (P, 8, 3)
    c = np.concatenate([corners, np.ones(corners.shape[:2] + (1,))], 2) @ np.asarray(mvp, float).T  # clip (P, 8, 4)
    w = c[..., 3]
    out = np.zeros(len(lo), bool)
    for k in range(3):
        out |= np.all(c[..., k] < -w, axis=1) | np.all(c[..., k] > w, axis=1)
    return ~out


def boxes_meet(lo: np.ndarray, hi: np.ndarray, box, eps: float = 1e-4) -> np.ndarray:
    """Which of the boxes ``lo``, ``hi`` (P, 3) meet ``box`` (lo, hi; None: every one): (P,) bool."""
    if box is None:
        return np.ones(len(lo), bool)
    return np.all(lo <= box[1] + eps, axis=1) & np.all(hi >= box[0] - eps, axis=1)


@dataclass(frozen=True)
class CameraConfig:
    """The camera on the hemisphere.

    Defaults: radius 0.35 m and 80 deg field of view from the original implementation; 416 px
    is the detector's input size (the original rendered 800 px and resized).

    Per view, beyond the viewpoint (ours; fixed by default, as the paper's camera): ``distance``, a
    range of the hemisphere's radius (a phone held 0.3-1.5 m over a row); ``target_jitter``, half-widths
    (x, y, z metres) of a uniform shift of the look-at point (so the plant is not always at the centre);
    ``aspect``, a range of the pixel aspect fy / fx, log-uniform (a photograph resized to a square
    without keeping its shape, as many public sets are: 3:4 -> 1:1 is 0.75); ``fov``, a range of the
    horizontal field of view in degrees, uniform, in place of ``fov_deg`` (phones' main cameras and
    robots' lenses differ: a wider lens sees more of the row, each berry smaller). Drawn from
    ``seeds.camera_rng`` by ``view``, in that order (the field of view last: a recipe without it draws
    what it drew before).
    """

    radius: float = 0.35  # metres, original implementation
    image_size: int = 416  # pixels, square image (detector input size)
    fov_deg: float = 80.0  # degrees, original implementation
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)  # metres, the plant centre
    near: float = 0.01  # metres, clipping plane
    far: float = 5.0  # metres, clipping plane
    distance: tuple[float, float] | None = None  # metres, U(range) per view; None: radius
    target_jitter: tuple[float, float, float] = (0.0, 0.0, 0.0)  # metres, half-widths of U(-w, w)
    aspect: tuple[float, float] = (1.0, 1.0)  # fy / fx, log-uniform per view
    fov: tuple[float, float] | None = None  # degrees, U(range) per view; None: fov_deg

    def __post_init__(self):
        if not (self.radius > 0):
            raise RecipeError(f"camera.radius must be > 0 metres, got {self.radius}")
        if not (isinstance(self.image_size, int) and 16 <= self.image_size <= 4096):
            raise RecipeError(f"camera.image_size must be an integer in [16, 4096] pixels, got {self.image_size!r}")
        if not (1.0 <= self.fov_deg <= 170.0):
            raise RecipeError(f"camera.fov_deg must be in [1, 170] degrees, got {self.fov_deg}")
        if len(self.target) != 3:
            raise RecipeError(f"camera.target must be [x, y, z] metres, got {self.target!r}")
        object.__setattr__(self, "target", tuple(float(v) for v in self.target))
        if not (0 < self.near < self.far):
            raise RecipeError(f"camera.near and camera.far must satisfy 0 < near < far, got {self.near}, {self.far}")
        if self.distance is not None:
            object.__setattr__(self, "distance", recipe_range("camera", "distance", self.distance, 0.05, self.far / 2))
        j = self.target_jitter
        if not (isinstance(j, (tuple, list)) and len(j) == 3 and all(isinstance(x, (int, float)) and 0 <= x <= 5 for x in j)):
            raise RecipeError(f"camera.target_jitter must be [x, y, z] half-widths in [0, 5] metres, got {j!r}")
        object.__setattr__(self, "target_jitter", tuple(float(x) for x in j))
        object.__setattr__(self, "aspect", recipe_range("camera", "aspect", self.aspect, 0.25, 4.0))
        if self.fov is not None:
            object.__setattr__(self, "fov", recipe_range("camera", "fov", self.fov, 1.0, 170.0))

    @property
    def varies(self) -> bool:
        """Whether views draw a distance, look-at shift or aspect (``view``) beyond their viewpoint."""
        return (self.distance is not None or any(self.target_jitter) or self.aspect != (1.0, 1.0)
                or self.fov is not None)

    def view(self, theta: float, phi: float, rng: np.random.Generator | None) -> "Camera":
        """The camera of one view at viewpoint (theta, phi): its distance, look-at point, pixel aspect and
        field of view drawn from ``rng`` (``seeds.camera_rng``) where the recipe gives ranges; ``at``
        otherwise."""
        if not self.varies:
            return self.at(theta, phi)
        radius = float(rng.uniform(*self.distance)) if self.distance is not None else self.radius
        shift = rng.uniform(-1.0, 1.0, 3) * np.array(self.target_jitter)
        lo, hi = self.aspect
        aspect = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        fov = float(rng.uniform(*self.fov)) if self.fov is not None else self.fov_deg  # drawn last
        fixed = copy.copy(self)  # the drawn values set on a copy (dataclasses.replace would check them all again)
        for name, value in (("radius", radius), ("target", tuple((np.array(self.target) + shift).tolist())),
                            ("fov_deg", fov), ("distance", None), ("target_jitter", (0.0, 0.0, 0.0)),
                            ("aspect", (1.0, 1.0)), ("fov", None)):
            object.__setattr__(fixed, name, value)
        return Camera(theta=float(theta), phi=float(phi), config=fixed, aspect=aspect)

    def at(self, theta: float, phi: float) -> "Camera":
        """The camera at viewpoint (theta, phi) radians."""
        return Camera(theta=float(theta), phi=float(phi), config=self)


@dataclass(frozen=True)
class Workspace:
    """The workspace J: bounds on theta and phi (radians).

    The original's reachable mask is not published (implementation notes), so J is given by
    explicit bounds. Defaults: the full turn in theta; phi in [0, 1.2] rad, our choice, which keeps
    the camera at least r cos(1.2) = 0.13 m above the bed (phi = pi/2 would put it on the bed).
    A theta range of 2 pi or more is the full circle (theta wraps).
    """

    theta_min: float = -math.pi
    theta_max: float = math.pi
    phi_min: float = 0.0
    phi_max: float = 1.2

    def __post_init__(self):
        for name in ("theta_min", "theta_max", "phi_min", "phi_max"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise RecipeError(f"workspace.{name} must be a finite number of radians, got {v!r}")
        if not self.theta_min < self.theta_max:
            raise RecipeError(f"workspace.theta_min must be < theta_max, got {self.theta_min} and {self.theta_max}")
        if not 0.0 <= self.phi_min < self.phi_max <= math.pi / 2:
            raise RecipeError(
                f"workspace.phi_min and phi_max must satisfy 0 <= phi_min < phi_max <= pi/2, "
                f"got {self.phi_min} and {self.phi_max}"
            )

    @property
    def full_circle(self) -> bool:
        return self.theta_max - self.theta_min >= 2 * math.pi - 1e-12

    def contains(self, theta, phi) -> np.ndarray | bool:
        """Whether (theta, phi) radians lie in J (broadcasts over arrays)."""
        theta = np.asarray(theta, dtype=float)
        phi = np.asarray(phi, dtype=float)
        ok = (phi >= self.phi_min) & (phi <= self.phi_max)
        if not self.full_circle:
            span = self.theta_max - self.theta_min
            ok &= np.mod(theta - self.theta_min, 2 * math.pi) <= span
        return ok if ok.ndim else bool(ok)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n viewpoints (n, 2) [theta, phi] radians, uniform over J's area on the sphere.

        Area element sin(phi) dphi dtheta: theta uniform, cos(phi) uniform.
        """
        theta = rng.uniform(self.theta_min, self.theta_max, size=n)
        if self.full_circle:
            theta = np.mod(theta + math.pi, 2 * math.pi) - math.pi
        c = rng.uniform(math.cos(self.phi_max), math.cos(self.phi_min), size=n)
        phi = np.arccos(np.clip(c, -1.0, 1.0))
        return np.stack([theta, phi], axis=1)


@dataclass(frozen=True)
class Camera:
    """A camera at viewpoint (theta, phi) on the hemisphere, looking at the target."""

    theta: float
    phi: float
    config: CameraConfig = field(default_factory=CameraConfig)
    aspect: float = 1.0  # fy / fx (``CameraConfig.view`` draws it)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) pixels."""
        return self.config.image_size, self.config.image_size

    @property
    def position(self) -> np.ndarray:
        """Camera centre (3,) world metres."""
        return hemisphere_position(self.theta, self.phi, self.config.radius, self.config.target)

    @property
    def rotation(self) -> np.ndarray:
        """World -> camera rotation (3, 3): rows are the camera x, y, z axes in world coordinates."""
        t, p = self.theta, self.phi
        z = -np.array([math.sin(p) * math.cos(t), math.sin(p) * math.sin(t), math.cos(p)])  # forward
        y = np.array([math.cos(p) * math.cos(t), math.cos(p) * math.sin(t), -math.sin(p)])  # e_phi, down
        x = np.array([-math.sin(t), math.cos(t), 0.0])  # e_theta, right (= y x z)
        return np.stack([x, y, z])

    @property
    def world_to_camera(self) -> np.ndarray:
        """Homogeneous world -> camera transform (4, 4), camera frame as OpenCV."""
        R = self.rotation
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = -R @ self.position
        return T

    @property
    def K(self) -> np.ndarray:
        """Intrinsics (3, 3) pixels."""
        w, h = self.size
        return intrinsics(w, h, self.config.fov_deg, self.aspect)

    def world_to_clip(self) -> np.ndarray:
        """The OpenGL world -> clip transform (4, 4) of this camera: projection times view, row-major."""
        view = np.array(self.gl_view_matrix(), float).reshape(4, 4).T
        return np.array(self.gl_projection_matrix(), float).reshape(4, 4).T @ view

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> camera-frame points (N, 3) metres."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        R = self.rotation
        return (points - self.position) @ R.T

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) -> pixel coordinates (N, 2) and depths (N,) metres along the optical axis."""
        pc = self.to_camera(points)
        K = self.K
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([K[0, 0] * pc[:, 0] / z + K[0, 2], K[1, 1] * pc[:, 1] / z + K[1, 2]], axis=1)
        return uv, z

    # --- pybullet / OpenGL --------------------------------------------------------------------
    def gl_view_matrix(self) -> list[float]:
        """pybullet view matrix: OpenGL eye frame (x right, y up, z backward), column-major 16 floats."""
        M = np.diag([1.0, -1.0, -1.0, 1.0]) @ self.world_to_camera
        return M.T.ravel().tolist()

    def gl_projection_matrix(self, pixel_offset: tuple[float, float] = (0.0, 0.0)) -> list[float]:
        """pybullet projection matrix consistent with K, column-major 16 floats.

        ``pixel_offset`` (dx, dy) pixels moves the principal point given to the renderer so that its
        sampling rule lands on pixel centres: TinyRenderer samples pixel (col, row) at the point
        (col, row + 1) of our convention, so it needs (-0.5, +0.5) (``render_tiny.TINY_PIXEL_OFFSET``;
        measured: with it the rendered mask of a mesh equals its rasterised silhouette exactly).
        """
        w, h = self.size
        K = self.K.copy()
        K[0, 2] += pixel_offset[0]
        K[1, 2] += pixel_offset[1]
        n, f = self.config.near, self.config.far
        P = np.array(
            [
                [2 * K[0, 0] / w, 0.0, 1.0 - 2 * K[0, 2] / w, 0.0],
                [0.0, 2 * K[1, 1] / h, 2 * K[1, 2] / h - 1.0, 0.0],
                [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )
        return P.T.ravel().tolist()

    def depth_from_buffer(self, zbuf: np.ndarray) -> np.ndarray:
        """Convert pybullet's non-linear depth buffer (H, W) in [0, 1] to metres along the optical axis."""
        n, f = self.config.near, self.config.far
        return f * n / (f - (f - n) * np.asarray(zbuf, dtype=float))
