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
"""

from __future__ import annotations

import numpy as np

__all__ = ["plant_rng", "view_rng", "split_rng", "photo_rng", "bed_rng", "neighbour_rng", "camera_rng"]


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
