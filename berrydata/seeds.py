"""The seeding scheme of berrydata: every random draw of a dataset comes from one of these generators.

Each generator is ``np.random.default_rng(SeedSequence([seed, stream, ...]))`` with its own stream
number, so any plant or view can be recomputed alone, in any process, in any order:

* stream 0, ``plant_rng(seed, i)``: plant i's model (``plant.generate_plant``);
* stream 1, ``view_rng(seed, i, k)``: view k of plant i -- its pose (``camera.Workspace.sample``),
  then its lighting and pixel noise (``scene.Scene.render``), drawn in that order;
* stream 2, ``split_rng(seed)``: the permutation that splits the plants into train/val/test
  (``collect.assign_splits``);
* stream 3, ``photo_rng(seed, i, k)``: the camera effects of view k of plant i (``photo.sample_photo``;
  nothing is drawn from it when the recipe's ``[photo]`` is the identity);
* stream 4, ``bed_rng(seed, i)``: the bed around plant i -- its neighbours' places along the row and the
  bed's looks (``bed.sample_bed``; nothing is drawn when the recipe's scene is the paper's lone plant);
* stream 5, ``neighbour_rng(seed, i, k)``: the model of neighbour k of plant i (never a plant of the
  dataset: a neighbour is not shared between splits);
* stream 6, ``camera_rng(seed, i, k)``: view k's camera beyond its viewpoint -- distance, look-at point,
  pixel aspect (``camera.CameraConfig.view``; nothing is drawn when those are fixed).

``seed`` is the recipe's ``dataset.seed`` (berryrl's environment passes its ``plant_seed`` to
``plant_rng``). Changing a stream number or the order of the draws changes every dataset.

The scene's pixel noise is drawn by ``gaussian_draws``: a 16-bit uniform per value looked up in a
table of the standard normal's quantiles (``normal_quantiles``), the same distribution to 1/65536 in
probability, about 4x faster than drawing normals. (The photo's sensor noise draws float64 normals, as
it always has: a table there would change the field recipes' images.)
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["plant_rng", "view_rng", "split_rng", "photo_rng", "bed_rng", "neighbour_rng", "camera_rng",
           "normal_quantiles", "gaussian_draws"]


def plant_rng(seed: int, plant_id: int) -> np.random.Generator:
    """The generator of plant ``plant_id``'s model."""
    return np.random.default_rng(np.random.SeedSequence([seed, 0, plant_id]))


def view_rng(seed: int, plant_id: int, view_id: int) -> np.random.Generator:
    """The generator of one view: its pose, lighting and pixel noise."""
    return np.random.default_rng(np.random.SeedSequence([seed, 1, plant_id, view_id]))


def split_rng(seed: int) -> np.random.Generator:
    """The generator of the plants' split permutation."""
    return np.random.default_rng(np.random.SeedSequence([seed, 2]))


def photo_rng(seed: int, plant_id: int, view_id: int) -> np.random.Generator:
    """The generator of one view's camera effects (``berrydata.photo``)."""
    return np.random.default_rng(np.random.SeedSequence([seed, 3, plant_id, view_id]))


def bed_rng(seed: int, plant_id: int) -> np.random.Generator:
    """The generator of the bed around plant ``plant_id`` (``berrydata.bed``)."""
    return np.random.default_rng(np.random.SeedSequence([seed, 4, plant_id]))


def neighbour_rng(seed: int, plant_id: int, k: int) -> np.random.Generator:
    """The generator of neighbour ``k``'s model in the row of plant ``plant_id``."""
    return np.random.default_rng(np.random.SeedSequence([seed, 5, plant_id, k]))


def camera_rng(seed: int, plant_id: int, view_id: int) -> np.random.Generator:
    """The generator of one view's camera distance, look-at point and pixel aspect."""
    return np.random.default_rng(np.random.SeedSequence([seed, 6, plant_id, view_id]))


@functools.lru_cache(maxsize=1)
def normal_quantiles() -> np.ndarray:
    """The standard normal's quantiles at the 65536 midpoints: entry k is Phi^-1((k + 0.5) / 65536),
    float64, read-only (they reach +-4.3)."""
    from scipy.special import ndtri

    q = ndtri((np.arange(65536, dtype=np.float64) + 0.5) / 65536.0)
    q.setflags(write=False)
    return q


def gaussian_draws(rng: np.random.Generator, shape) -> np.ndarray:
    """Indices into ``normal_quantiles`` (uint16 of ``shape``), one uniform 16-bit draw each: a table of
    the quantiles times sigma, indexed by them, is Gaussian noise of that sigma."""
    return rng.integers(0, 65536, size=shape, dtype=np.uint16)
