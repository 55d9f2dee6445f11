"""The world: ground, bed and one plant, rendered from a camera by one of two backends.

A ``Scene`` describes the world once, independently of the renderer: everything static of the plant
(crown, petioles, leaflets, berry stems) merged into one body, each berry a body of its own (so that
the per-pixel ids tell berries apart, ``Render.berry_mask``), then the planting hole, the bed and the
ground. A backend turns that description into pixels:

* ``tiny`` -- pybullet's TinyRenderer (CPU; ``berrydata.render_tiny``);
* ``gl`` -- OpenGL through moderngl on a headless EGL context: Mesa llvmpipe on a CPU, the GPU
  where there is one (``berrydata.render_gl``).

Both implement the same lighting model (ambient + shadowed diffuse and specular, TinyRenderer's
formula), the same textures (``scene_textures``) and sample pixel centres in ``camera``'s pixel
convention, so the exact visibility of ``annotate`` holds for either. ``renderer = "auto"`` (the
default) takes ``gl`` where a headless context can be made and ``tiny`` otherwise.

Lighting (direction, colour, ambient/diffuse/specular) is sampled per view from the recipe's
ranges, and the original's Gaussian pixel noise (sigma 0.007 on a [0, 1] scale) is added to RGB.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from . import mesh as meshes
from .bed import BedLook, beds_mesh
from .camera import Camera
from .errors import RecipeError, RendererError, recipe_range
from .flowers import flower_texture, flowers_mesh
from .plant import BERRY_LOOKS, LEAF_LOOKS, STAGES, Plant

__all__ = ["SceneConfig", "Render", "Lighting", "Scene", "Body", "RENDERERS", "scene_bodies", "scene_textures",
           "pixel_noise", "renderer_info", "describe_renderer"]

RENDERERS = ("auto", "gl", "tiny")
N_BERRY_TEXTURE_VARIANTS = BERRY_LOOKS  # plant.Berry.texture_variant's range (as many more: the sunlit look)
_TEXTURE_SEED = 20240917  # textures are fixed: the same in every process and run




@dataclass(frozen=True)
class SceneConfig:
    """The world and its rendering. Ranges are uniform per view. Defaults are ours unless noted."""

    # "auto": gl where a headless OpenGL context can be made, else tiny; "gl": moderngl (EGL);
    # "tiny": pybullet's TinyRenderer. pybullet's own EGL plugin is not offered: it crashes on meshes
    # given as vertex arrays and loses or swaps textures once bodies are removed (measured with llvmpipe).
    renderer: str = "auto"
    shadows: bool = True
    noise_sigma: float = 0.007  # Gaussian pixel noise on a [0, 1] scale: the original implementation
    light_elevation_deg: tuple[float, float] = (35.0, 85.0)  # the sun above the horizon
    light_azimuth_deg: tuple[float, float] = (-180.0, 180.0)
    light_color_jitter: float = 0.08  # each RGB channel of the light in 1 +- jitter
    ambient: tuple[float, float] = (0.45, 0.7)
    diffuse: tuple[float, float] = (0.35, 0.6)
    specular: tuple[float, float] = (0.0, 0.1)
    # a view's chance of an overcast sky (ours; 0: the sun in every view, the paper's), and how thick the
    # cloud then is, U(range) in (0, 1] (``Lighting.clouded``)
    overcast: float = 0.0
    cloud: tuple[float, float] = (0.5, 1.0)
    bed_width: float = 0.8  # metres, raised bed across y (a typical Californian bed is 0.8-1.3 m)
    bed_height: float = 0.15  # metres above the furrow dirt
    # gl only: the sun's shadow map (texels a side) covers the square of half-width shadow_extent
    # metres about the plant (1 m: a 0.35 m plant's shadow at the lowest sun, 35 deg, lands within
    # 0.85 m); 1024 texels give 2 mm texels, finer than TinyRenderer's (~12 mm at 416 px).
    shadow_map_size: int = 1024
    shadow_extent: float = 1.0
    # gl only: the CUDA device to render on (matched through EGL_CUDA_DEVICE_NV); -1 = the first
    # EGL device (the only one on a CPU machine). Not part of the image: rendering is the same on any.
    gl_device: int = -1

    def __post_init__(self):
        if self.renderer not in RENDERERS:
            raise RecipeError(f"scene.renderer must be one of {', '.join(RENDERERS)}, got {self.renderer!r}")
        if not isinstance(self.shadows, bool):
            raise RecipeError(f"scene.shadows must be true or false, got {self.shadows!r}")
        if not (isinstance(self.noise_sigma, (int, float)) and 0 <= self.noise_sigma <= 0.5):
            raise RecipeError(f"scene.noise_sigma must be in [0, 0.5], got {self.noise_sigma!r}")
        object.__setattr__(self, "light_elevation_deg", recipe_range("scene", "light_elevation_deg", self.light_elevation_deg, 1, 90))
        object.__setattr__(self, "light_azimuth_deg", recipe_range("scene", "light_azimuth_deg", self.light_azimuth_deg, -360, 360))
        object.__setattr__(self, "ambient", recipe_range("scene", "ambient", self.ambient, 0, 2))
        object.__setattr__(self, "diffuse", recipe_range("scene", "diffuse", self.diffuse, 0, 2))
        object.__setattr__(self, "specular", recipe_range("scene", "specular", self.specular, 0, 2))
        if isinstance(self.overcast, bool) or not (isinstance(self.overcast, (int, float)) and 0 <= self.overcast <= 1):
            raise RecipeError(f"scene.overcast must be a share in [0, 1], got {self.overcast!r}")
        object.__setattr__(self, "cloud", recipe_range("scene", "cloud", self.cloud, 0, 1))
        if self.cloud[0] <= 0:
            raise RecipeError(f"scene.cloud must satisfy 0 < low <= high <= 1, got {list(self.cloud)}")
        if not (0 <= self.light_color_jitter <= 0.5):
            raise RecipeError(f"scene.light_color_jitter must be in [0, 0.5], got {self.light_color_jitter}")
        if not (0.2 <= self.bed_width <= 5):
            raise RecipeError(f"scene.bed_width must be in [0.2, 5] metres, got {self.bed_width}")
        if not (0 <= self.bed_height <= 1):
            raise RecipeError(f"scene.bed_height must be in [0, 1] metres, got {self.bed_height}")
        if isinstance(self.shadow_map_size, bool) or not (isinstance(self.shadow_map_size, int) and 64 <= self.shadow_map_size <= 8192):
            raise RecipeError(f"scene.shadow_map_size must be an integer in [64, 8192] texels, got {self.shadow_map_size!r}")
        if not (isinstance(self.shadow_extent, (int, float)) and 0.1 <= self.shadow_extent <= 10):
            raise RecipeError(f"scene.shadow_extent must be in [0.1, 10] metres, got {self.shadow_extent!r}")
        if isinstance(self.gl_device, bool) or not (isinstance(self.gl_device, int) and self.gl_device >= -1):
            raise RecipeError(f"scene.gl_device must be an integer >= -1 (a CUDA device, -1 = the first EGL device), "
                              f"got {self.gl_device!r}")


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
    cloud: float = 0.0  # 0: the sun (hard shadows); up to 1: behind cloud (``SceneConfig.overcast``)

    @staticmethod
    def sample(cfg: SceneConfig, rng: np.random.Generator) -> "Lighting":
        el = math.radians(rng.uniform(*cfg.light_elevation_deg))
        az = math.radians(rng.uniform(*cfg.light_azimuth_deg))
        d = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        col = tuple(float(c) for c in np.clip(1.0 + rng.uniform(-1, 1, 3) * cfg.light_color_jitter, 0, 1.5))
        light = Lighting(d, col, float(rng.uniform(*cfg.ambient)), float(rng.uniform(*cfg.diffuse)),
                         float(rng.uniform(*cfg.specular)))
        if cfg.overcast > 0 and rng.random() < cfg.overcast:  # drawn last: without overcast, as before
            light = light.clouded(float(rng.uniform(*cfg.cloud)))
        return light

    def clouded(self, cloud: float) -> "Lighting":
        """This light with the sun behind cloud ``cloud`` in (0, 1]: the sky fills in what the sun loses
        (the ambient term gains half the direct light's loss), the direct light and its highlight fade by
        that share (the highlight entirely) and the shadows fade with it (gl; TinyRenderer's shadows
        are on or off: off from 0.5)."""
        lost = self.diffuse * 0.7 * cloud
        return Lighting(self.direction, self.color, self.ambient + 0.5 * lost, self.diffuse - lost,
                        self.specular * (1.0 - cloud), cloud)


@dataclass
class Render:
    """One rendered view.

    rgb: (H, W, 3) uint8 with pixel noise; seg: (H, W) int32 body ids (-1 = sky), the backend's own
    numbering; berry_of_body: body id -> berry id; berry_mask: (H, W) int32 berry id per pixel, -1 elsewhere.
    """

    rgb: np.ndarray
    seg: np.ndarray
    berry_of_body: dict[int, int]
    lighting: Lighting
    berry_mask: np.ndarray = field(init=False)

    def __post_init__(self):
        # one lookup a pixel: entry b + 1 of the table is the berry of body b, entry 0 the sky's -1
        lut = np.full(int(self.seg.max(initial=-1)) + 2, -1, np.int32)
        for b, i in self.berry_of_body.items():
            if b + 1 < len(lut):  # a body drawn nowhere in this view
                lut[b + 1] = i
        self.berry_mask = lut[self.seg + 1]


@dataclass(frozen=True)
class Body:
    """One body of the world: a textured trimesh in world metres, static.

    ``texture`` names one of ``scene_textures`` ("plant", "flower", "dirt", "mulch", "berry_<stage>_<k>");
    ``berry_id`` is the berry it is, or None.
    """

    mesh: object
    texture: str
    berry_id: int | None = None
    caster: bool = True  # casts a shadow (the gl backend's shadow map is fitted to the casters)
    gloss: float = 0.0  # a white highlight of the sun (the mulch's glare; gl only)
    ground: bool = False  # the bed and the ground: the shadow map's depth range is fitted to the rest
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)  # a berry's flesh texels times this (its ripeness; gl only)


@functools.lru_cache(maxsize=1)
def scene_textures() -> dict[str, np.ndarray]:
    """The world's texture atlases: name -> (H, W, 3) uint8 RGB, row k at v = k / H (v up).

    Fixed (seeded), the same in every process; the backends upload exactly these texels.
    """
    rng = np.random.default_rng(_TEXTURE_SEED)
    tex = {"plant": meshes.plant_texture(rng), "dirt": meshes.dirt_texture(rng), "mulch": meshes.mulch_texture(rng)}
    for si in range(len(STAGES)):
        for k in range(N_BERRY_TEXTURE_VARIANTS):
            tex[f"berry_{si}_{k}"] = meshes.berry_texture(si, rng)
    tex["flower"] = flower_texture(rng)  # drawn after the paper's: the textures before it are as they were
    for tone in ("silver", "white"):  # the bed's looks (``berrydata.bed``), drawn after the flower
        tex[f"mulch_{tone}"] = meshes.mulch_texture(rng, tone=tone)
    tex["sand"] = meshes.dirt_texture(rng, base=(178, 150, 114))
    for si in range(len(STAGES)):  # the sunlit look: variants N .. 2N - 1 (plant.PlantConfig.sunlit_berries)
        for k in range(N_BERRY_TEXTURE_VARIANTS, 2 * N_BERRY_TEXTURE_VARIANTS):
            tex[f"berry_{si}_{k}"] = meshes.berry_texture(si, rng, style="sunlit")
    for name in LEAF_LOOKS[1:]:  # the leaves' looks (plant.PlantConfig.leaf_variety, old_leaves), drawn last
        tex[name] = meshes.leaf_look_texture(tex["plant"], name, rng)
    for a in tex.values():
        a.setflags(write=False)
    return tex


def scene_bodies(plant: Plant, leaflet_size: float, config: SceneConfig, look: BedLook | None = None) -> list[Body]:
    """The world around ``plant`` as bodies, in drawing order.

    The plant first (its highest triangles first: every camera looks down at the plant, so this is
    roughly near-to-far and TinyRenderer's early depth test skips shading more hidden leaf pixels), a
    body for each of its leaves' looks beyond the paper's (``plant.LEAF_LOOKS``, each of its atlas),
    then each berry, then the planting holes, the bed and the ground (after the plant: near-to-far
    order saves ~20 % of a TinyRenderer frame). ``look`` is the bed's (``bed.sample_bed``; None: the
    paper's flat black bed over brown dirt).
    """
    look = look or BedLook()
    bodies = []
    for k in sorted({0, *(s.look for s in plant.leaf_stems)}):  # one body per leaf look (the paper's: one)
        static = meshes.plant_static_mesh(plant, leaflet_size, k)
        order = np.argsort(-static.vertices[static.faces].mean(1)[:, 2], kind="stable")
        bodies.append(Body(meshes.reordered(static, order), LEAF_LOOKS[k]))
    blossoms = flowers_mesh(plant.flowers)
    if blossoms is not None:
        bodies.append(Body(blossoms, "flower"))
    for berry, m in zip(plant.berries, meshes.berry_world_meshes(plant.berries)):
        bodies.append(Body(m, f"berry_{berry.stage}_{berry.texture_variant}", berry.berry_id,
                           gloss=berry.gloss, tint=berry.tint))
    hole = meshes.disc_mesh(look.hole, 0.0008, uv_scale=0.1)  # planting hole, over the plastic
    for x, y in plant.crowns:
        m = hole if (x, y) == (0.0, 0.0) else meshes.transformed(hole, np.eye(3), (x, y, 0.0))
        bodies.append(Body(m, "dirt", caster=False, ground=True))
    bed = beds_mesh(look, config.bed_width, config.bed_height, plant.crowns)  # and the beds beside it
    bodies.append(Body(bed, look.mulch, gloss=look.gloss, ground=True))
    bodies.append(Body(meshes.quad_mesh(8.0, 8.0, -config.bed_height, uv_repeat=10.0), look.ground, caster=False,
                       ground=True))
    return bodies


def _backend(config: SceneConfig):
    """The backend object for ``config.renderer`` ("auto" resolved here, in this process).

    The one import circle of berry, on purpose: this factory imports the backends, which import this
    module's world description (``Body``, ``Lighting``, ``SceneConfig``, ``scene_textures``), so that
    nothing above the scene knows which backend renders."""
    name = config.renderer
    if name in ("gl", "auto"):
        from .render_gl import GLBackend

        try:
            return GLBackend(config)
        except RendererError:
            if name == "gl":
                raise
    from .render_tiny import TinyBackend

    return TinyBackend(config)


def describe_renderer(info) -> str:
    """One line naming a renderer record (``renderer_info``, a manifest's ``renderer``):
    'gl (Mesa/X.org, llvmpipe (...), OpenGL 4.5 ...)', 'tiny (pybullet TinyRenderer)' or
    'an unrecorded renderer'."""
    if not isinstance(info, dict):
        return "an unrecorded renderer"
    if info.get("backend") == "gl":
        return f"gl ({info.get('vendor')}, {info.get('renderer')}, OpenGL {info.get('version')})"
    return "tiny (pybullet TinyRenderer)" if info.get("backend") == "tiny" else str(info.get("backend", "?"))


def renderer_info(config: SceneConfig) -> dict:
    """Which backend ``config`` renders with here, without rendering: {"backend", and for gl "vendor",
    "renderer", "version"}. "auto" is resolved (gl where a context can be made, else tiny).

    The gl probe runs in a child process, so that this process holds no GL context (a process that
    forks rendering workers must not). Raises ``RendererError`` for "gl" where no context can be made.
    """
    if config.renderer == "tiny":
        return {"backend": "tiny"}
    from .render_gl import probe

    try:
        return probe(config.gl_device)
    except RendererError:
        if config.renderer == "gl":
            raise
        return {"backend": "tiny"}


class Scene:
    """The world holding (after ``set_plant``) one plant, rendered by one backend.

    ``renderer`` names the backend in use ("tiny" or "gl"); ``info`` describes it (for gl the
    driver's vendor, renderer and version strings).
    """

    def __init__(self, config: SceneConfig | None = None, leaflet_size: float = 0.11):
        self.config = config or SceneConfig()
        self.leaflet_size = leaflet_size
        self.backend = _backend(self.config)
        self.renderer: str = self.backend.name
        self.plant: Plant | None = None
        self.look = BedLook()
        self.berry_of_body: dict[int, int] = {}
        self.berry_meshes: dict[int, object] = {}

    @property
    def info(self) -> dict:
        return self.backend.info()

    def set_bodies(self, bodies: list[Body]) -> list[int]:
        """Replace the world by these bodies alone (no plant); returns their body ids (``Render.seg``)."""
        ids = self.backend.set_bodies(bodies)
        self.plant = None
        self.berry_of_body, self.berry_meshes = {}, {}
        return ids

    def set_plant(self, plant: Plant, look: BedLook | None = None) -> None:
        """Replace the world's plant (a row of them: ``bed.sample_bed``): every body is removed and the
        world is rebuilt around it, on a bed of ``look`` (None: the paper's)."""
        bodies = scene_bodies(plant, self.leaflet_size, self.config, look)
        ids = self.backend.set_bodies(bodies, top=None if look is None else look.top)
        self.plant, self.look = plant, look or BedLook()
        self.berry_of_body = {i: b.berry_id for i, b in zip(ids, bodies) if b.berry_id is not None}
        self.berry_meshes = {b.berry_id: b.mesh for b in bodies if b.berry_id is not None}

    def render(self, camera: Camera, rng: np.random.Generator, lighting: Lighting | None = None) -> Render:
        """Render RGB (with pixel noise) and per-pixel body ids from ``camera``; lighting sampled from rng."""
        if lighting is None:
            lighting = Lighting.sample(self.config, rng)
        rgb, seg = self.backend.draw(camera, lighting)
        if self.config.noise_sigma > 0:
            noisy = rgb.astype(np.int16)
            noisy += pixel_noise(rng, rgb.shape, self.config.noise_sigma)
            rgb = np.clip(noisy, 0, 255).astype(np.uint8)
        return Render(rgb, seg, dict(self.berry_of_body), lighting)

    def close(self) -> None:
        if self.backend is not None:
            self.backend.close()
            self.backend = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
