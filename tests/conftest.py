"""Shared fixtures: one tiny dataset, collected once per session with real pybullet."""

from __future__ import annotations

import pytest

from berrydata.recipe import Recipe


def tiny_recipe(**overrides) -> Recipe:
    """5 plants x 3 views at 160 px: every split gets a plant (3 / 1 / 1)."""
    base = {
        "dataset.num_plants": 5,
        "dataset.num_views": 3,
        "dataset.splits": {"train": 0.6, "val": 0.2, "test": 0.2},
        "dataset.name": "tiny",
        "camera.image_size": 160,
    }
    base.update(overrides)
    return Recipe().override(**base)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    from berrydata.collect import collect

    out = tmp_path_factory.mktemp("tiny") / "ds"
    manifest = collect(tiny_recipe(), out, workers=2)
    return out, manifest
