"""The pybullet world: ground, bed and one plant, rendered from a camera.

One ``Scene`` owns one pybullet client (DIRECT mode). The world is built for the renderer:
TinyRenderer's cost grows with the number of bodies, so everything static of the plant (crown,
petioles, leaflets, berry stems) is merged into one body, and each berry is a body of its own so
that the segmentation mask tells berries apart (``Render.berry_mask``).

Lighting (direction, colour, ambient/diffuse/specular) is sampled per view from the recipe's
ranges, and the original's Gaussian pixel noise (sigma 0.007 on a [0, 1] scale) is added to RGB.
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
from dataclasses import dataclass, field

import cv2
import numpy as np


def _import_pybullet():
    """Import pybullet without its build-time banner (printed by C code on stderr)."""
    import sys

    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        sys.stderr.flush()
        saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    except (OSError, ValueError, AttributeError):  # no usable fd 2
        import pybullet

        return pybullet
    try:
        os.dup2(devnull, 2)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


pb = _import_pybullet()

from . import mesh as meshes
from .camera import Camera
from .errors import RecipeError
from .plant import STAGES, Plant

__all__ = ["SceneConfig", "Render", "Lighting", "Scene"]

N_BERRY_TEXTURE_VARIANTS = 3
#: TinyRenderer samples pixel (col, row) at (col, row + 1) in camera.py's pixel convention; this
#: principal-point offset makes it sample pixel centres (see Camera.gl_projection_matrix).
TINY_PIXEL_OFFSET = (-0.5, 0.5)  # must match plant.Berry.texture_variant's range
_TEXTURE_SEED = 20240917  # textures are fixed: the same in every process and run


def _pair(cfgname, name, v, lo=-math.inf, hi=math.inf):
    if not (isinstance(v, (tuple, list)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)):
        raise RecipeError(f"{cfgname}.{name} must be a pair [low, high] of numbers, got {v!r}")
    a, b = float(v[0]), float(v[1])
    if not (lo <= a <= b <= hi):
        raise RecipeError(f"{cfgname}.{name} must satisfy {lo} <= low <= high <= {hi}, got {list(v)}")
    return (a, b)


@dataclass(frozen=True)
class SceneConfig:
    """The world and its rendering. Ranges are uniform per view. Defaults are ours unless noted."""

    # TinyRenderer (CPU, deterministic on every machine). pybullet 3.2.7's EGL plugin is not offered:
    # it crashes on meshes given as vertex arrays and, with OBJ files, loses or swaps textures once
    # bodies are removed (measured here with Mesa llvmpipe).
    renderer: str = "tiny"
    shadows: bool = True
    noise_sigma: float = 0.007  # Gaussian pixel noise on a [0, 1] scale: the original implementation
    light_elevation_deg: tuple[float, float] = (35.0, 85.0)  # the sun above the horizon
    light_azimuth_deg: tuple[float, float] = (-180.0, 180.0)
    light_color_jitter: float = 0.08  # each RGB channel of the light in 1 +- jitter
    ambient: tuple[float, float] = (0.45, 0.7)
    diffuse: tuple[float, float] = (0.35, 0.6)
    specular: tuple[float, float] = (0.0, 0.1)
    bed_width: float = 0.8  # metres, raised bed across y (a typical Californian bed is 0.8-1.3 m)
    bed_height: float = 0.15  # metres above the furrow dirt

    def __post_init__(self):
        if self.renderer != "tiny":
            raise RecipeError(f"scene.renderer must be 'tiny' (the only renderer supported), got {self.renderer!r}")
        if not isinstance(self.shadows, bool):
            raise RecipeError(f"scene.shadows must be true or false, got {self.shadows!r}")
        if not (isinstance(self.noise_sigma, (int, float)) and 0 <= self.noise_sigma <= 0.5):
            raise RecipeError(f"scene.noise_sigma must be in [0, 0.5], got {self.noise_sigma!r}")
        object.__setattr__(self, "light_elevation_deg", _pair("scene", "light_elevation_deg", self.light_elevation_deg, 1, 90))
        object.__setattr__(self, "light_azimuth_deg", _pair("scene", "light_azimuth_deg", self.light_azimuth_deg, -360, 360))
        object.__setattr__(self, "ambient", _pair("scene", "ambient", self.ambient, 0, 2))
        object.__setattr__(self, "diffuse", _pair("scene", "diffuse", self.diffuse, 0, 2))
        object.__setattr__(self, "specular", _pair("scene", "specular", self.specular, 0, 2))
        if not (0 <= self.light_color_jitter <= 0.5):
            raise RecipeError(f"scene.light_color_jitter must be in [0, 0.5], got {self.light_color_jitter}")
        if not (0.2 <= self.bed_width <= 5):
            raise RecipeError(f"scene.bed_width must be in [0.2, 5] metres, got {self.bed_width}")
        if not (0 <= self.bed_height <= 1):
            raise RecipeError(f"scene.bed_height must be in [0, 1] metres, got {self.bed_height}")


@functools.lru_cache(maxsize=8)
def _noise_table(sigma: float) -> np.ndarray:
    """Rounded Gaussian quantiles: entry k is rint(255 sigma Phi^-1((k + 0.5) / 65536)), int16."""
    from scipy.special import ndtri

    q = (np.arange(65536, dtype=np.float64) + 0.5) / 65536.0
    return np.rint(255.0 * sigma * ndtri(q)).astype(np.int16)


def pixel_noise(rng: np.random.Generator, shape, sigma: float) -> np.ndarray:
    """Gaussian pixel noise of ``sigma`` (on a [0, 1] scale), rounded to integer levels: int16 array.

    Inverse-CDF sampling from 16-bit uniforms through a table: the same distribution as rounding
    N(0, (255 sigma)^2) (to 1/65536 in probability), about 4x faster than drawing normals.
    Since RGB values are integers, rint(rgb + n) = rgb + rint(n): the result is exact to add.
    """
    u = rng.integers(0, 65536, size=shape, dtype=np.uint16)
    return _noise_table(float(sigma))[u]


@dataclass(frozen=True)
class Lighting:
    direction: tuple[float, float, float]  # unit vector towards the light, world
    color: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float

    @staticmethod
    def sample(cfg: SceneConfig, rng: np.random.Generator) -> "Lighting":
        el = math.radians(rng.uniform(*cfg.light_elevation_deg))
        az = math.radians(rng.uniform(*cfg.light_azimuth_deg))
        d = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        col = tuple(float(c) for c in np.clip(1.0 + rng.uniform(-1, 1, 3) * cfg.light_color_jitter, 0, 1.5))
        return Lighting(d, col, float(rng.uniform(*cfg.ambient)), float(rng.uniform(*cfg.diffuse)),
                        float(rng.uniform(*cfg.specular)))


@dataclass
class Render:
    """One rendered view.

    rgb: (H, W, 3) uint8 with pixel noise; seg: (H, W) int32 pybullet body ids (-1 = sky);
    berry_of_body: body id -> berry id; berry_mask: (H, W) int32 berry id per pixel, -1 elsewhere.
    """

    rgb: np.ndarray
    seg: np.ndarray
    berry_of_body: dict[int, int]
    lighting: Lighting
    berry_mask: np.ndarray = field(init=False)

    def __post_init__(self):
        lut_keys = np.array(sorted(self.berry_of_body), dtype=np.int64)
        mask = np.full(self.seg.shape, -1, np.int32)
        if len(lut_keys):
            lut = np.full(int(max(lut_keys.max(), self.seg.max())) + 2, -1, np.int32)
            for b, i in self.berry_of_body.items():
                lut[b] = i
            valid = self.seg >= 0
            mask[valid] = lut[self.seg[valid]]
        self.berry_mask = mask


class Scene:
    """A pybullet DIRECT client holding the world and (after ``set_plant``) one plant."""

    def __init__(self, config: SceneConfig | None = None, leaflet_size: float = 0.11):
        self.config = config or SceneConfig()
        self.leaflet_size = leaflet_size
        self.client = pb.connect(pb.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="berry-tex-")
        self._texture_files = self._write_textures()
        self._textures = None
        self.plant: Plant | None = None
        self.berry_of_body: dict[int, int] = {}
        self.berry_meshes: dict[int, object] = {}

    # -- setup ---------------------------------------------------------------------------------
    def _write_textures(self) -> dict[str, str]:
        rng = np.random.default_rng(_TEXTURE_SEED)
        files = {}

        def save(name, tex):
            path = os.path.join(self._tmp.name, name + ".png")
            cv2.imwrite(path, np.ascontiguousarray(np.flipud(tex)[..., ::-1]))  # v-up RGB -> PNG rows, BGR
            files[name] = path

        save("plant", meshes.plant_texture(rng))
        save("dirt", meshes.dirt_texture(rng))
        save("mulch", meshes.mulch_texture(rng))
        for si in range(len(STAGES)):
            for k in range(N_BERRY_TEXTURE_VARIANTS):
                save(f"berry_{si}_{k}", meshes.berry_texture(si, rng))
        return files

    def add_mesh(self, mesh, texture: str | None = None, position=(0.0, 0.0, 0.0), rgba=(1, 1, 1, 1)) -> int:
        """Add a static body for a textured trimesh (world metres); returns its pybullet body id.

        ``texture`` names one of the scene's atlases ("plant", "dirt", "mulch", "berry_<stage>_<k>").
        """
        c = self.client
        normals = mesh.vertex_normals
        vs = pb.createVisualShape(
            pb.GEOM_MESH,
            vertices=mesh.vertices.tolist(),
            indices=mesh.faces.ravel().tolist(),
            uvs=mesh.visual.uv.tolist(),
            normals=normals.tolist(),
            physicsClientId=c,
        )
        body = pb.createMultiBody(baseMass=0, baseVisualShapeIndex=vs, basePosition=list(position), physicsClientId=c)
        if texture is not None:
            pb.changeVisualShape(body, -1, textureUniqueId=self._textures[texture], rgbaColor=list(rgba),
                                 specularColor=[0.2, 0.2, 0.2], physicsClientId=c)
        return body

    def _build_world(self):
        """Ground, bed and planting hole. Built after the plant: TinyRenderer draws bodies in
        creation order and tests depth before shading, so near-to-far order saves ~20 % a frame."""
        cfg = self.config
        self.add_mesh(meshes.disc_mesh(0.06, 0.0008, uv_scale=0.1), "dirt")  # planting hole, over the plastic
        self.add_mesh(meshes.box_mesh(8.0, cfg.bed_width, 0.0, -cfg.bed_height, 0.1), "mulch")
        self.add_mesh(meshes.quad_mesh(8.0, 8.0, -cfg.bed_height, uv_repeat=10.0), "dirt")

    def clear(self):
        """Remove every body (textures stay loaded)."""
        c = self.client
        if self._textures is None:
            # textures live as long as the client: loaded once, never with resetSimulation
            self._textures = {n: pb.loadTexture(path, physicsClientId=c) for n, path in self._texture_files.items()}
        for i in reversed(range(pb.getNumBodies(physicsClientId=c))):
            pb.removeBody(pb.getBodyUniqueId(i, physicsClientId=c), physicsClientId=c)

    def set_plant(self, plant: Plant) -> None:
        """Replace the world's plant: every body is removed and the world is rebuilt around it."""
        self.clear()
        self.plant = plant
        static = meshes.plant_static_mesh(plant, self.leaflet_size)
        # Highest triangles first: every camera looks down at the plant, so this is roughly
        # near-to-far and TinyRenderer's early depth test skips shading more hidden leaf pixels.
        order = np.argsort(-static.vertices[static.faces].mean(1)[:, 2], kind="stable")
        static = meshes.reordered(static, order)
        self.add_mesh(static, "plant")
        self.berry_of_body = {}
        self.berry_meshes = {}
        for berry in plant.berries:
            world = meshes.berry_world_mesh(berry)
            body = self.add_mesh(world, f"berry_{berry.stage}_{berry.texture_variant}")
            self.berry_of_body[body] = berry.berry_id
            self.berry_meshes[berry.berry_id] = world
        self._build_world()

    # -- rendering -----------------------------------------------------------------------------
    def render(self, camera: Camera, rng: np.random.Generator, lighting: Lighting | None = None) -> Render:
        """Render RGB (with pixel noise) and segmentation from ``camera``; lighting sampled from rng."""
        if lighting is None:
            lighting = Lighting.sample(self.config, rng)
        w, h = camera.size
        _, _, rgba, _, seg = pb.getCameraImage(
            w, h,
            viewMatrix=camera.gl_view_matrix(),
            projectionMatrix=camera.gl_projection_matrix(TINY_PIXEL_OFFSET),
            lightDirection=list(lighting.direction),
            lightColor=list(lighting.color),
            lightDistance=3.0,
            shadow=int(self.config.shadows),
            lightAmbientCoeff=lighting.ambient,
            lightDiffuseCoeff=lighting.diffuse,
            lightSpecularCoeff=lighting.specular,
            renderer=pb.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3]
        seg = np.asarray(seg, dtype=np.int32).reshape(h, w)
        if self.config.noise_sigma > 0:
            noisy = rgb.astype(np.int16)
            noisy += pixel_noise(rng, rgb.shape, self.config.noise_sigma)
            rgb = np.clip(noisy, 0, 255).astype(np.uint8)
        else:
            rgb = rgb.copy()
        return Render(rgb, seg, dict(self.berry_of_body), lighting)

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                pb.disconnect(physicsClientId=self.client)
            except pb.error:  # already gone
                pass
            self.client = -1
        self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
