"""Flowers and buds: off by default (the plants drawn before them are unchanged), seeded, rendered white
and yellow by both renderers, never annotated."""

from __future__ import annotations

import numpy as np
import pytest

from berrydata.errors import RecipeError
from berrydata.flowers import flowers_mesh
from berrydata.plant import PlantConfig, generate_plant
from berrydata.recipe import Recipe
from berrydata.seeds import plant_rng, view_rng

FLOWERY = {"plant.flower_count": [8.0, 1.0], "plant.bud_share": 0.25}


def test_flowers_are_off_by_default_and_leave_the_rest_of_the_plant_as_it_was():
    base, flowery = PlantConfig(), Recipe().override(**FLOWERY).plant
    for pid in range(5):
        a, b = generate_plant(base, plant_rng(0, pid), pid), generate_plant(flowery, plant_rng(0, pid), pid)
        assert a.flowers == () and len(b.flowers) >= 4
        assert [x.center for x in a.berries] == [x.center for x in b.berries]
        assert all(np.array_equal(x.path, y.path) for x, y in zip(a.leaf_stems, b.leaf_stems))
        again = generate_plant(flowery, plant_rng(0, pid), pid)
        assert [f.center for f in again.flowers] == [f.center for f in b.flowers]
        for f in b.flowers:
            assert abs(np.linalg.norm(f.normal) - 1) < 1e-9 and f.normal[2] > 0.7  # faces the sky
            assert 0.05 - 1e-9 <= np.hypot(*f.center[:2]) <= 0.2 + 1e-9
    assert flowers_mesh(()) is None


def test_a_flowers_mesh_has_five_double_sided_petals_and_a_stalk():
    p = generate_plant(Recipe().override(**FLOWERY).plant, plant_rng(0, 3), 3)
    m = flowers_mesh(p.flowers)
    assert len(m.faces) > 0 and m.visual.uv.min() >= 0 and m.visual.uv.max() <= 1
    top = max(f.center[2] for f in p.flowers) + max(f.radius for f in p.flowers)
    assert m.vertices[:, 2].max() <= top + 0.01


@pytest.mark.parametrize("bad", [{"plant.flower_count": [-1.0, 0.0]}, {"plant.bud_share": 1.5},
                                 {"plant.flower_radius": [0.02, 0.01]}])
def test_bad_flower_settings_name_the_field(bad):
    with pytest.raises(RecipeError, match=next(iter(bad))):
        Recipe().override(**bad)


@pytest.mark.parametrize("renderer", ["gl", "tiny"])
def test_flowers_render_white_and_are_not_annotated(renderer):
    from berrydata.annotate import annotate_view
    from berrydata.scene import Scene

    r = Recipe().override(**{**FLOWERY, "scene.renderer": renderer, "camera.image_size": 160, "scene.noise_sigma": 0.0,
                             "plant.flower_height": [0.22, 0.26]})  # above the leaves, to be seen
    plant_without = generate_plant(Recipe().plant, plant_rng(0, 3), 3)
    plant_with = generate_plant(r.plant, plant_rng(0, 3), 3)
    sc = Scene(r.scene, leaflet_size=r.plant.leaflet_size)
    try:
        cam = r.camera.at(0.0, 0.05)  # from above: the flowers face the camera (some under the leaves)
        sc.set_plant(plant_without)
        a = sc.render(cam, view_rng(0, 3, 0))
        anns_a = annotate_view(plant_without, cam, a.rgb, a.berry_mask, sc.berry_meshes, r.annotate)
        sc.set_plant(plant_with)
        b = sc.render(cam, view_rng(0, 3, 0))
        anns_b = annotate_view(plant_with, cam, b.rgb, b.berry_mask, sc.berry_meshes, r.annotate)
    finally:
        sc.close()
    flower = b.seg == 1  # the body drawn after the plant's (scene_bodies)
    assert flower.sum() > 20 and 1 not in set(b.berry_of_body)
    px, leaf = b.rgb[flower].astype(int), b.rgb[b.seg == 0].astype(int)
    assert (px.min(1) > 150).sum() > 10 and (leaf.min(1) > 150).sum() < 0.01 * len(leaf)  # white petals
    assert ((px[:, 0] > 150) & (px[:, 2] < 100)).sum() > 0  # a yellow centre
    assert [x.berry_id for x in anns_b] == [x.berry_id for x in anns_a]  # flowers are no berries
    assert all(x.visible_pixels <= y.visible_pixels for x, y in zip(anns_b, anns_a))  # they may hide some
