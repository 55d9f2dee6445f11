"""Recipes: the whole description of a dataset, read from TOML, overridable from flags.

A recipe has one table per concern; each is a frozen dataclass that lives with the code it
configures and validates itself (``RecipeError`` names the bad field)::

    [dataset]    DatasetConfig  (this module)  seed, counts, splits, image format
    [camera]     camera.CameraConfig           radius, image size, field of view
    [workspace]  camera.Workspace              bounds of theta and phi
    [plant]      plant.PlantConfig             the plant generator's distributions
    [scene]      scene.SceneConfig             renderer, lighting ranges, pixel noise
    [annotate]   annotate.AnnotateConfig       occlusion filter, threshold, rejected berries
    [photo]      photo.PhotoConfig             the camera's effects: exposure, white balance, blur, noise, JPEG
    [bed]        bed.BedConfig                 the row around the plant, the mulch's and the ground's looks

``Recipe()`` -- every default -- is the embedded demo recipe (``datasets/demo.toml`` spells it out).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

from .annotate import AnnotateConfig
from .bed import BedConfig
from .camera import CameraConfig, Workspace
from .errors import RecipeError
from .photo import PhotoConfig
from .plant import PlantConfig
from .scene import SceneConfig

__all__ = ["DatasetConfig", "Recipe", "load_recipe", "recipe_from_dict", "SPLITS"]

SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class DatasetConfig:
    """What to collect and how to write it."""

    name: str = "demo"
    seed: int = 0
    num_plants: int = 20  # demo: 20 plants x 10 views = 200 images
    num_views: int = 10
    splits: tuple[tuple[str, float], ...] = (("train", 0.7), ("val", 0.1), ("test", 0.2))  # by plant
    image_format: str = "jpg"  # "jpg" or "png"
    jpeg_quality: int = 95

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise RecipeError(f"dataset.name must be a non-empty string, got {self.name!r}")
        for key, lo in (("seed", 0), ("num_plants", 1), ("num_views", 1)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise RecipeError(f"dataset.{key} must be an integer >= {lo}, got {v!r}")
        if self.seed >= 2 ** 63:
            raise RecipeError(f"dataset.seed must be < 2**63, got {self.seed}")
        splits = self.splits
        if isinstance(splits, dict):
            splits = tuple(splits.items())
        try:
            splits = tuple((str(k), float(v)) for k, v in splits)
        except (TypeError, ValueError):
            raise RecipeError(f"dataset.splits must map split names to fractions, got {self.splits!r}") from None
        for k, v in splits:
            if k not in SPLITS:
                raise RecipeError(f"dataset.splits: unknown split {k!r} (known: {', '.join(SPLITS)})")
            if not (0.0 <= v <= 1.0):
                raise RecipeError(f"dataset.splits.{k} must be a fraction in [0, 1], got {v}")
        if not splits or not math.isclose(sum(v for _, v in splits), 1.0, abs_tol=1e-6):
            raise RecipeError(f"dataset.splits must sum to 1, got {dict(splits)}")
        object.__setattr__(self, "splits", tuple(sorted(splits, key=lambda kv: SPLITS.index(kv[0]))))
        if self.image_format not in ("jpg", "png"):
            raise RecipeError(f"dataset.image_format must be 'jpg' or 'png', got {self.image_format!r}")
        if isinstance(self.jpeg_quality, bool) or not isinstance(self.jpeg_quality, int) or not 1 <= self.jpeg_quality <= 100:
            raise RecipeError(f"dataset.jpeg_quality must be an integer in [1, 100], got {self.jpeg_quality!r}")

    @property
    def num_images(self) -> int:
        return self.num_plants * self.num_views


_SECTIONS: dict[str, type] = {
    "dataset": DatasetConfig,
    "camera": CameraConfig,
    "workspace": Workspace,
    "plant": PlantConfig,
    "scene": SceneConfig,
    "annotate": AnnotateConfig,
    "photo": PhotoConfig,
    "bed": BedConfig,
}


@dataclass(frozen=True)
class Recipe:
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    workspace: Workspace = field(default_factory=Workspace)
    plant: PlantConfig = field(default_factory=PlantConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    annotate: AnnotateConfig = field(default_factory=AnnotateConfig)
    photo: PhotoConfig = field(default_factory=PhotoConfig)
    bed: BedConfig = field(default_factory=BedConfig)

    def __post_init__(self):
        if self.bed.beds and self.bed.bed_pitch[0] < self.scene.bed_width + 0.2:
            raise RecipeError(f"bed.bed_pitch must be at least scene.bed_width + 0.2 metres (the beds' sloping "
                              f"sides), got {list(self.bed.bed_pitch)} with bed_width {self.scene.bed_width}")

    def to_dict(self) -> dict:
        """Plain JSON/TOML-ready dict (tuples as lists, splits as a table)."""
        out = {}
        for name in _SECTIONS:
            sec = {}
            for f in dataclasses.fields(getattr(self, name)):
                v = getattr(getattr(self, name), f.name)
                if name == "dataset" and f.name == "splits":
                    v = {k: fr for k, fr in v}
                elif isinstance(v, tuple):
                    v = list(v)
                sec[f.name] = v
            out[name] = sec
        return out

    def override(self, **dotted) -> "Recipe":
        """A copy with fields replaced: ``recipe.override(**{"dataset.seed": 3})``. None values are skipped."""
        d = self.to_dict()
        for key, value in dotted.items():
            if value is None:
                continue
            sec, _, name = key.partition(".")
            if sec not in d or name not in d[sec]:
                raise RecipeError(f"unknown recipe field {key!r}")
            d[sec][name] = value
        return recipe_from_dict(d)


def _coerce(cls, name: str, section: str, value):
    """TOML values to the dataclass field's type: lists to tuples, ints to floats where floats are wanted."""
    hints = typing.get_type_hints(cls)
    hint = hints.get(name)
    origin = typing.get_origin(hint)
    if isinstance(value, list):
        value = tuple(value)
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if hint is float and not isinstance(value, float):
        raise RecipeError(f"{section}.{name} must be a number, got {value!r}")
    if hint is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise RecipeError(f"{section}.{name} must be an integer, got {value!r}")
    if hint is bool and not isinstance(value, bool):
        raise RecipeError(f"{section}.{name} must be true or false, got {value!r}")
    if hint is str and not isinstance(value, str):
        raise RecipeError(f"{section}.{name} must be a string, got {value!r}")
    if origin is tuple and not isinstance(value, (tuple, dict)):
        raise RecipeError(f"{section}.{name} must be a list, got {value!r}")
    return value


def recipe_from_dict(data: dict) -> Recipe:
    """Build and validate a recipe from nested tables; unknown tables or keys are errors."""
    if not isinstance(data, dict):
        raise RecipeError("a recipe must be a table of tables")
    kwargs = {}
    for section, value in data.items():
        if section not in _SECTIONS:
            raise RecipeError(f"unknown recipe table [{section}] (known: {', '.join(_SECTIONS)})")
        if not isinstance(value, dict):
            raise RecipeError(f"recipe entry {section!r} must be a table")
        cls = _SECTIONS[section]
        names = {f.name for f in dataclasses.fields(cls)}
        for key in value:
            if key not in names:
                raise RecipeError(f"unknown key {key!r} in [{section}] (known: {', '.join(sorted(names))})")
        try:
            kwargs[section] = cls(**{k: _coerce(cls, k, section, v) for k, v in value.items()})
        except TypeError as e:  # a value of a type the validators did not foresee
            raise RecipeError(f"[{section}]: {e}") from None
    return Recipe(**kwargs)


EMBEDDED = Path(__file__).with_name("recipes")  # recipes shipped with berrydata, by name: "paper"


def embedded_recipes() -> list[str]:
    """The names of the recipes shipped with berrydata (``load_recipe(name)``)."""
    return sorted(p.stem for p in EMBEDDED.glob("*.toml"))


def load_recipe(path: str | Path) -> Recipe:
    """Read a TOML recipe; missing tables and keys take the defaults. A name without a file of that name
    is one of the embedded recipes (``embedded_recipes()``: "paper", the paper's 7000 images)."""
    path = Path(path)
    if not path.exists() and path.suffix == "" and (EMBEDDED / f"{path.name}.toml").is_file() and path.name == str(path):
        path = EMBEDDED / f"{path.name}.toml"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecipeError(f"recipe file not found: {path}") from None
    except OSError as e:
        raise RecipeError(f"cannot read recipe {path}: {e.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RecipeError(f"recipe {path} is not valid TOML: {e}") from None
    return recipe_from_dict(data)
