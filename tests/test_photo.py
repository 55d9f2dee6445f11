"""berrydata.photo: the camera's effects, seeded per view, recorded, identity by default."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from berrydata.collect import collect
from berrydata.errors import RecipeError
from berrydata.photo import PhotoConfig, apply_photo, sample_photo

from .conftest import tiny_recipe

WIDE = {"photo.exposure_ev": [-1.0, 1.0], "photo.gain_red": [0.8, 1.2], "photo.gain_blue": [0.8, 1.2],
        "photo.defocus_p": 0.5, "photo.defocus_px": [0.5, 1.5], "photo.motion_p": 0.5, "photo.motion_px": [2.0, 6.0],
        "photo.sensor_noise": [0.0, 0.02], "photo.jpeg_quality": [60, 90]}


def test_the_default_is_the_identity_and_draws_nothing():
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    assert sample_photo(PhotoConfig(), rng) == {} and rng.bit_generator.state == state
    img = np.random.default_rng(1).integers(0, 256, (8, 8, 3), dtype=np.uint8)
    assert apply_photo(img, {}) is img


def test_each_effect_does_what_it_says():
    img = np.full((32, 32, 3), 100, np.uint8)
    base = {"exposure_ev": 0.0, "gain_red": 1.0, "gain_blue": 1.0, "defocus_px": 0.0, "motion_px": 0.0,
            "motion_deg": 0.0, "sensor_noise": 0.0, "jpeg_quality": 0, "noise_seed": 0}
    assert np.array_equal(apply_photo(img, base), img)
    brighter = apply_photo(img, {**base, "exposure_ev": 1.0})
    assert brighter.mean() > 120  # twice the linear light
    warm = apply_photo(img, {**base, "gain_red": 1.5, "gain_blue": 0.7})
    assert warm[..., 0].mean() > 100 > warm[..., 2].mean() and abs(float(warm[..., 1].mean()) - 100) < 1
    edge = np.zeros((32, 32, 3), np.uint8)
    edge[:, 16:] = 200
    assert apply_photo(edge, {**base, "defocus_px": 2.0})[:, 15].mean() > 20  # the edge spreads
    noisy = apply_photo(img, {**base, "sensor_noise": 0.05})
    assert noisy.std() > 5 and np.array_equal(noisy, apply_photo(img, {**base, "sensor_noise": 0.05}))


def test_sensor_noise_is_gaussian_of_its_sigma_and_seeded():
    """The sensor noise on a mid-grey image: its levels have the drawn sigma, no bias and Gaussian
    tails, and the view's seed gives the same draw."""
    img = np.full((300, 300, 3), 128, np.uint8)
    p = {"exposure_ev": 0.0, "gain_red": 1.0, "gain_blue": 1.0, "defocus_px": 0.0, "motion_px": 0.0,
         "motion_deg": 0.0, "sensor_noise": 0.02, "jpeg_quality": 0, "noise_seed": 7}
    d = apply_photo(img, p).astype(np.float64) - 128.0
    assert abs(d.mean()) < 0.05 and abs(d.std() - 0.02 * 255) < 0.05 * 0.02 * 255
    tail = math.erfc(10.5 / (0.02 * 255) / math.sqrt(2))  # |d| >= 11 levels: |noise| >= 10.5 levels
    assert abs((np.abs(d) >= 11).mean() - tail) < 0.003  # Gaussian tails (3.95 %; sd of the share 0.0004)
    assert np.array_equal(apply_photo(img, p), apply_photo(img, p))
    assert not np.array_equal(apply_photo(img, p), apply_photo(img, {**p, "noise_seed": 8}))


@pytest.mark.parametrize("bad", [{"exposure_ev": (1.0, -1.0)}, {"defocus_p": 2.0}, {"jpeg_quality": (50.5, 60)},
                                 {"sensor_noise": (0.0, 9.0)}, {"gain_red": "warm"}])
def test_bad_ranges_name_the_field(bad):
    with pytest.raises(RecipeError, match="photo." + next(iter(bad))):
        PhotoConfig(**bad)


@pytest.mark.slow
def test_a_recipe_with_photo_effects_changes_the_images_not_the_labels_and_is_seeded(tmp_path):
    small = {"dataset.num_plants": 3, "dataset.num_views": 2, "camera.image_size": 96}
    off, on, again = tmp_path / "off", tmp_path / "on", tmp_path / "again"
    collect(tiny_recipe(**small), off, workers=1)
    collect(tiny_recipe(**small, **WIDE), on, workers=1)
    collect(tiny_recipe(**small, **WIDE), again, workers=1)
    for split in ("train", "val", "test"):
        a = json.loads((off / "annotations" / f"instances_{split}.json").read_text())
        b = json.loads((on / "annotations" / f"instances_{split}.json").read_text())
        assert a["annotations"] == b["annotations"]  # the labels are the scene's
        assert all("photo" not in i for i in a["images"]) and all("photo" in i for i in b["images"])
        for i, j in zip(a["images"], b["images"]):
            assert (off / "images" / split / i["file_name"]).read_bytes() != (on / "images" / split / j["file_name"]).read_bytes()
            assert (on / "images" / split / j["file_name"]).read_bytes() == (again / "images" / split / j["file_name"]).read_bytes()
    m = json.loads((on / "dataset.json").read_text())
    assert m["recipe"]["photo"]["motion_px"] == [2.0, 6.0]  # recorded in the manifest


def test_the_field_recipe_turns_on_flowers_and_camera_effects_and_the_paper_recipe_stays_exact():
    from berrydata.recipe import Recipe, embedded_recipes, load_recipe

    assert {"paper", "field"} <= set(embedded_recipes())
    field, paper = load_recipe("field"), load_recipe("paper")
    assert field.photo.active and field.plant.flower_count[0] > 0 and field.workspace.phi_max < 1.2
    assert not paper.photo.active and paper.plant.flower_count == (0.0, 0.0)
    assert paper.plant == Recipe().plant and paper.scene == Recipe().scene  # the paper's world, as it was


def test_exposure_and_white_balance_by_lookup_are_the_formula_on_every_pixel():
    """``apply_photo``'s colour step looks each 8-bit value up in a table of the formula's values at the
    256 levels: the same float32 image, bit for bit, as the formula (sRGB decoded, scaled, encoded,
    clipped) run on every pixel, for gains of both signs of EV and for the identity."""
    from berrydata import photo

    rng = np.random.default_rng(5)
    rgb = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    rgb[0, :3] = [[0, 0, 0], [255, 255, 255], [10, 128, 250]]
    for g in ([1.0, 1.0, 1.0], [0.85, 1.0, 1.15], [1.2 * 2 ** 0.9, 2 ** 0.9, 0.8 * 2 ** 0.9], [0.7, 0.5, 0.9]):
        gains = np.asarray(g, np.float32)
        img = rgb.astype(np.float32) / 255.0
        if not np.allclose(gains, 1.0):
            img = np.clip(photo._to_srgb(np.clip(photo._to_linear(img) * gains, 0.0, 1.0)), 0.0, 1.0).astype(np.float32)
        got = photo._colour(rgb, gains)
        assert got.dtype == np.float32 and np.array_equal(got, img)
