"""The bed around the plant ([bed]) and the camera's per-view draws ([camera] distance, target_jitter,
aspect): off by default (the paper's lone plant, drawn as before), seeded, rendered and annotated."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from berrydata.bed import BedConfig, BedLook, bed_top_mesh, sample_bed
from berrydata.camera import CameraConfig
from berrydata.errors import RecipeError
from berrydata.plant import PlantConfig, generate_plant, plant_row
from berrydata.recipe import Recipe, load_recipe
from berrydata.render import plant_world, view_camera
from berrydata.seeds import neighbour_rng, plant_rng, view_rng

ROW = {"bed.neighbours": 2, "bed.spacing": [0.3, 0.35], "bed.jitter": 0.02, "bed.mulch": ["silver", "white"],
       "bed.wrinkles": [0.01, 0.02], "bed.gloss": [0.5, 1.0], "bed.ground": ["sand"]}


def test_the_paper_bed_is_the_lone_plant_and_draws_nothing():
    cfg = PlantConfig()
    plant = generate_plant(cfg, plant_rng(0, 4), 4)
    same, look = sample_bed(BedConfig(), cfg, 0, plant)
    assert same is plant and look == BedLook() and BedConfig().is_paper
    assert plant.crowns == ((0.0, 0.0),)


def test_a_row_keeps_the_plants_berries_first_and_numbers_its_neighbours_after_them():
    r = Recipe().override(**ROW)
    row, look = plant_world(r, 3)
    plant = generate_plant(r.plant, plant_rng(r.dataset.seed, 3), 3)
    n = len(plant.berries)
    assert row.plant_id == 3 and len(row.crowns) == 5 and row.crowns[0] == (0.0, 0.0)
    assert [b.center for b in row.berries[:n]] == [b.center for b in plant.berries]  # the plant as it was
    assert [b.berry_id for b in row.berries] == list(range(len(row.berries))) and len(row.berries) > n
    xs = sorted(x for x, _ in row.crowns)
    gaps = np.diff(xs)
    assert all(0.3 - 0.04 - 1e-9 <= g <= 0.35 + 0.04 + 1e-9 for g in gaps)  # spacing +- jitter on both
    assert all(abs(y) <= 0.02 + 1e-12 for _, y in row.crowns)
    # neighbour k is the model of neighbour_rng(seed, plant, k), every part moved with its crown
    i = n
    for k, (x, y) in enumerate(row.crowns[1:], start=1):
        nb = generate_plant(r.plant, neighbour_rng(r.dataset.seed, 3, k), 3)
        for b in nb.berries:
            assert np.allclose(row.berries[i].center, np.add(b.center, (x, y, 0.0)))
            assert np.allclose(row.berries[i].stem, b.stem + (x, y, 0.0)) and row.berries[i].stage == b.stage
            i += 1
    assert i == len(row.berries)
    assert look.mulch in ("mulch_silver", "mulch_white") and look.ground == "sand"
    assert 0.01 <= look.wrinkles <= 0.02 and 0.5 <= look.gloss <= 1.0
    again, look2 = plant_world(r, 3)
    assert [b.center for b in again.berries] == [b.center for b in row.berries] and look2 == look
    # neighbours are not plants of the dataset (no plant shared between splits)
    dataset = {tuple(generate_plant(r.plant, plant_rng(r.dataset.seed, p), p).berries[0].center) for p in range(30)}
    assert not dataset & {tuple(generate_plant(r.plant, neighbour_rng(r.dataset.seed, 3, k), 3).berries[0].center)
                          for k in range(1, 5)}


def test_plant_row_of_one_plant_at_the_origin_is_that_plant():
    p = generate_plant(PlantConfig(), plant_rng(1, 0), 0)
    one = plant_row([p], [(0.0, 0.0)])
    assert [b.center for b in one.berries] == [b.center for b in p.berries] and one.crowns == p.crowns


def test_the_folded_bed_top_lies_under_the_plants_and_is_flat_at_the_crowns():
    look = BedLook(wrinkles=0.015, folds=7)
    m = bed_top_mesh(2.0, 0.5, [(0.0, 0.0), (0.3, 0.0)], look)
    z = m.vertices[:, 2]
    assert z.max() <= 0 and z.min() >= -0.015 - 1e-12 and z.min() < -0.01
    near = np.hypot(m.vertices[:, 0] - 0.3, m.vertices[:, 1]) < 0.015
    assert near.any() and np.abs(z[near]).max() < 0.002
    assert (m.face_normals[:, 2] > 0).all()  # faces up: drawn from above, culled from below
    assert m.visual.uv[:, 0].min() >= 0 and m.visual.uv[:, 0].max() <= 4 + 1e-9


@pytest.mark.parametrize("bad", [{"bed.neighbours": -1}, {"bed.neighbours": 1.5}, {"bed.spacing": [0.4, 0.3]},
                                 {"bed.mulch": ["plaid"]}, {"bed.ground": []}, {"bed.wrinkles": [0, 1]},
                                 {"camera.distance": [1.0, 0.5]}, {"camera.aspect": [0.0, 1.0]},
                                 {"camera.target_jitter": [0.1, 0.1]}, {"plant.old_leaves": 1.5},
                                 {"plant.leaf_variety": -0.1}, {"plant.old_leaves": True}])
def test_bad_bed_and_camera_settings_name_the_field(bad):
    with pytest.raises(RecipeError, match=next(iter(bad)).split(".")[1]):
        Recipe().override(**bad)


def test_a_fixed_camera_draws_nothing_and_a_varied_one_draws_in_its_ranges():
    fixed = CameraConfig()
    assert not fixed.varies and fixed.view(0.3, 0.4, None) == fixed.at(0.3, 0.4)
    cfg = CameraConfig(distance=(0.5, 1.0), target_jitter=(0.2, 0.1, 0.0), aspect=(0.75, 1.33))
    rng = np.random.default_rng(0)
    for _ in range(20):
        cam = cfg.view(0.0, 0.0, rng)
        assert 0.5 <= cam.config.radius <= 1.0
        assert abs(cam.config.target[0]) <= 0.2 and abs(cam.config.target[1]) <= 0.1 and cam.config.target[2] == 0
        assert 0.75 <= cam.aspect <= 1.33
        K = cam.K
        assert math.isclose(K[1, 1], cam.aspect * K[0, 0])
        # from above, the camera is its distance over the look-at point
        assert np.allclose(cam.position, np.add(cam.config.target, (0, 0, cam.config.radius)))
    # a point projects where the anisotropic pinhole says
    cam = cfg.view(0.0, 0.0, np.random.default_rng(1))
    uv, z = cam.project(np.add(cam.config.target, [[0.05, 0.05, 0.0]]))
    pc = cam.to_camera(np.add(cam.config.target, [[0.05, 0.05, 0.0]]))[0]
    assert np.allclose(uv[0], [cam.K[0, 0] * pc[0] / pc[2] + 208, cam.K[1, 1] * pc[1] / pc[2] + 208])


def test_the_view_camera_of_a_recipe_is_seeded_by_plant_and_view():
    r = Recipe().override(**{"camera.distance": [0.4, 0.9], "camera.aspect": [0.8, 1.25]})
    a = view_camera(r, 2, 5, view_rng(r.dataset.seed, 2, 5))
    b = view_camera(r, 2, 5, view_rng(r.dataset.seed, 2, 5))
    c = view_camera(r, 2, 6, view_rng(r.dataset.seed, 2, 6))
    assert a == b and a != c
    # the viewpoint is the one the paper's camera takes: drawn first from view_rng, as before
    p = view_camera(Recipe(), 2, 5, view_rng(0, 2, 5))
    assert (a.theta, a.phi) == (p.theta, p.phi) and p.config == Recipe().camera


@pytest.mark.parametrize("renderer", ["gl", "tiny"])
def test_a_row_renders_and_annotates_the_neighbours_berries(renderer, tmp_path):
    from berrydata.collect import collect

    r = Recipe().override(**{**ROW, "scene.renderer": renderer, "camera.image_size": 160, "dataset.num_plants": 2,
                             "dataset.num_views": 3, "camera.distance": [0.8, 0.9], "workspace.phi_max": 0.2,
                             "bed.neighbours": 1})
    collect(r, tmp_path / "ds")
    images, anns = [], []
    for s in ("train", "val", "test"):
        f = tmp_path / "ds" / "annotations" / f"instances_{s}.json"
        if f.exists():
            d = json.loads(f.read_text())
            images += d["images"]
            anns += d["annotations"]
    assert images and all(i["bed"]["plants"] == 3 and i["bed"]["ground"] == "sand" for i in images)
    own = {pid: len(generate_plant(r.plant, plant_rng(r.dataset.seed, pid), pid).berries) for pid in range(2)}
    plant_of = {i["id"]: i["plant_id"] for i in images}
    assert any(a["berry_id"] >= own[plant_of[a["image_id"]]] for a in anns)  # a neighbour's berry, annotated


def test_glare_brightens_the_mulch_in_the_sun_with_gl_only():
    from berrydata.scene import Lighting, Scene

    r = Recipe().override(**{"scene.renderer": "gl", "camera.image_size": 96, "scene.noise_sigma": 0.0})
    plant = generate_plant(r.plant, plant_rng(0, 0), 0)
    light = Lighting((0.0, 0.0, 1.0), (1.0, 1.0, 1.0), 0.5, 0.5, 0.0)  # the sun straight above: glare mid-frame
    cam = r.camera.at(0.0, 0.0)
    with Scene(r.scene) as sc:
        sc.set_plant(plant, BedLook(gloss=0.0))
        dull = sc.render(cam, np.random.default_rng(0), light)
        sc.set_plant(plant, BedLook(gloss=1.0))
        shiny = sc.render(cam, np.random.default_rng(0), light)
        n_bodies = len(sc.backend._bodies)
        sc.set_plant(plant)
        paper = sc.render(cam, np.random.default_rng(0), light)
    bed = dull.seg == n_bodies - 2  # the bed: the body before the ground (scene_bodies)
    assert bed.sum() > 100
    assert np.array_equal(dull.rgb, paper.rgb)  # no glare: the paper's formula exactly
    d = shiny.rgb[bed].astype(int) - dull.rgb[bed].astype(int)
    assert d.min() >= 0 and d.max() > 60 and (d.max(1) > 20).sum() > 50  # a bright highlight, never darker
    assert np.array_equal(shiny.rgb[~bed], dull.rgb[~bed])


def test_the_field_recipe_is_a_row_seen_from_above_and_the_paper_recipe_stays_the_paper():
    field, paper = load_recipe("field"), load_recipe("paper")
    assert field.bed.neighbours >= 2 and field.camera.varies and field.workspace.phi_max <= 0.5
    assert paper.bed.is_paper and not paper.camera.varies


def test_on_a_tabletop_the_berries_beyond_the_gutter_hang_over_its_edge():
    cfg = PlantConfig(hang_beyond=0.12, hang_length=(0.04, 0.2))
    hung = 0
    for pid in range(6):
        p = generate_plant(cfg, plant_rng(0, pid), pid)
        for b in p.berries:
            x, y, z = b.center
            if abs(y) > 0.12:  # over the edge: below the gutter's top, its stem over the edge
                hung += 1
                assert -0.2 - 1e-9 <= z <= -0.04 + 1e-9 and abs(y) >= 0.12 + b.radius - 1e-9
                over = b.stem[np.argmin(np.abs(np.abs(b.stem[:, 1]) - 0.12))]
                assert over[2] >= 0 and b.stem[-1][2] < 0
            else:
                assert z >= b.radius - 1e-9  # resting on the gutter's top
    assert hung >= 10
    assert PlantConfig().hang_beyond is None
    with pytest.raises(RecipeError, match="hang_beyond"):
        PlantConfig(hang_beyond=-0.1)


def test_the_tabletop_recipe_looks_across_a_raised_gutter_from_the_aisle():
    t = load_recipe("tabletop")
    assert t.plant.hang_beyond == t.scene.bed_width / 2 and t.scene.bed_height >= 0.5
    assert t.workspace.phi_min > 1.0 and t.bed.neighbours >= 2 and t.camera.target[2] < 0


def test_the_sunlit_look_and_the_berries_gloss_are_drawn_last_and_keep_the_plant():
    from berrydata.scene import scene_textures

    base = PlantConfig()
    skin = PlantConfig(sunlit_berries=1.0, berry_gloss=(0.3, 0.6))
    for pid in range(4):
        a, b = generate_plant(base, plant_rng(0, pid), pid), generate_plant(skin, plant_rng(0, pid), pid)
        assert [x.center for x in a.berries] == [x.center for x in b.berries]  # the same plant
        assert all(x.texture_variant + 3 == y.texture_variant for x, y in zip(a.berries, b.berries))
        assert all(x.gloss == 0 for x in a.berries) and len({y.gloss for y in b.berries}) == 1
        assert all(0.3 <= y.gloss <= 0.6 for y in b.berries)
    tex = scene_textures()
    red = [k for k in tex if k.startswith("berry_0_")]
    assert sorted(red) == [f"berry_0_{k}" for k in range(6)]
    assert tex["berry_0_3"][10:90].reshape(-1, 3).mean(0)[0] > tex["berry_0_0"][10:90].reshape(-1, 3).mean(0)[0] + 10
    long = generate_plant(PlantConfig(berry_elongation=(1.5, 1.6)), plant_rng(0, 0), 0)
    assert all(1.5 <= b.shape[0] <= 1.6 for b in long.berries)


def test_the_leaves_looks_are_drawn_last_keep_the_plant_and_render_with_both_renderers():
    """``leaf_variety`` gives a plant's leaves one lighter or darker green, ``old_leaves`` turns single
    leaves red-brown or yellow: drawn after everything else (the same plant, berry for berry and leaf for
    leaf), each look a body of its own atlas (the paper's plant is one body, as before). Rendered, the
    berries' pixels are where they were and an old plant's leaves are redder than a young one's."""
    from berrydata.plant import LEAF_LOOKS, OLD_LOOKS, VARIETY_LOOKS
    from berrydata.scene import Lighting, Scene, SceneConfig, scene_bodies, scene_textures

    base = PlantConfig()
    assert all(s.look == 0 for s in generate_plant(base, plant_rng(0, 0), 0).leaf_stems)
    for pid in range(4):
        a = generate_plant(base, plant_rng(0, pid), pid)
        old = generate_plant(PlantConfig(old_leaves=1.0), plant_rng(0, pid), pid)
        varied = generate_plant(PlantConfig(leaf_variety=1.0, old_leaves=0.3), plant_rng(0, pid), pid)
        for p in (old, varied):
            assert [x.center for x in a.berries] == [x.center for x in p.berries]
            assert all(np.array_equal(x.path, y.path) and x.leaflets == y.leaflets for x, y in zip(a.leaf_stems, p.leaf_stems))
        assert {s.look for s in old.leaf_stems} <= set(OLD_LOOKS)
        assert {s.look for s in varied.leaf_stems} - set(OLD_LOOKS) in ({VARIETY_LOOKS[0]}, {VARIETY_LOOKS[1]})
    tex = scene_textures()
    assert all(tex[n].shape == tex["plant"].shape for n in LEAF_LOOKS)
    leaf = (slice(10, 240), slice(10, 240))  # inside the leaf-top quadrant
    red = lambda t: float((t[..., 0].astype(int) - t[..., 1]).mean())  # noqa: E731
    assert red(tex["plant_old_red"][leaf]) > red(tex["plant"][leaf]) + 40
    assert tex["plant_light"][leaf].mean() > tex["plant"][leaf].mean() > tex["plant_dark"][leaf].mean()
    assert np.array_equal(tex["plant_old_red"][300:, 300:], tex["plant"][300:, 300:])  # the crown as it was
    young, old = generate_plant(base, plant_rng(0, 1), 1), generate_plant(PlantConfig(old_leaves=1.0), plant_rng(0, 1), 1)
    assert [b.texture for b in scene_bodies(young, 0.11, SceneConfig())][:2] == ["plant", "berry_" + str(young.berries[0].stage) + f"_{young.berries[0].texture_variant}"]
    looks = [b.texture for b in scene_bodies(old, 0.11, SceneConfig()) if b.texture.startswith("plant")]
    assert looks[0] == "plant" and set(looks[1:]) == {LEAF_LOOKS[k] for k in {s.look for s in old.leaf_stems}}
    cam = CameraConfig(image_size=96).at(0.3, 0.4)
    light = Lighting((0.3, 0.2, 0.93), (1.0, 1.0, 1.0), 0.6, 0.5, 0.1)
    for renderer in ("gl", "tiny"):
        with Scene(SceneConfig(renderer=renderer, noise_sigma=0.0)) as sc:
            sc.set_plant(young)
            ry = sc.render(cam, np.random.default_rng(0), light)
            sc.set_plant(old)
            ro = sc.render(cam, np.random.default_rng(0), light)
        assert np.array_equal(ry.berry_mask, ro.berry_mask), renderer
        plant_px = (ry.seg == 0) & (ry.berry_mask < 0)  # the young plant's one body: leaves, stems, crown
        leaves_o = plant_px & (ro.seg > 0) & (ro.berry_mask < 0)  # the same pixels, now an old leaf's body
        assert leaves_o.sum() > 100, renderer
        assert red(ro.rgb[leaves_o]) > red(ry.rgb[leaves_o]) + 15, renderer


def test_a_continuous_ripeness_colours_each_berry_between_the_stages_and_keeps_its_label():
    """``ripeness_spread``: each berry's ripeness is its stage's place on the ramp moved by less than
    half a step, so its label is its stage's exactly (ripe iff the ripeness is above RIPE_ABOVE); its
    flesh is the ramp's colour there (gl: the stage's flesh texels times the berry's tint); drawn last
    (the same plant otherwise), and recorded in each annotation."""
    from berrydata.coco import annotation_record
    from berrydata.annotate import BerryAnnotation
    from berrydata.plant import RIPE_ABOVE, RIPENESS_RAMP, STAGES, ripeness_rgb
    from berrydata.scene import Lighting, Scene, SceneConfig

    assert ripeness_rgb(RIPENESS_RAMP.index("red_1")) == STAGES[0].rgb and ripeness_rgb(0) == STAGES[-1].rgb
    mid = ripeness_rgb(4.5)  # half-way from pink_4 to red_1
    assert all(min(a, b) <= m <= max(a, b) for m, a, b in zip(mid, ripeness_rgb(4), ripeness_rgb(5)))
    n_ripe = 0
    for pid in range(8):
        a = generate_plant(PlantConfig(), plant_rng(1, pid), pid)
        b = generate_plant(PlantConfig(ripeness_spread=0.9), plant_rng(1, pid), pid)
        assert [x.center for x in a.berries] == [x.center for x in b.berries] and all(x.ripeness is None for x in a.berries)
        for x in b.berries:
            assert abs(x.ripeness - RIPENESS_RAMP.index(STAGES[x.stage].name)) < 0.45 + 1e-9
            assert (x.ripeness > RIPE_ABOVE) == (STAGES[x.stage].label == "ripe")
            assert np.allclose(np.array(STAGES[x.stage].rgb) * x.tint, ripeness_rgb(x.ripeness), atol=1e-3)
            n_ripe += STAGES[x.stage].label == "ripe"
    assert n_ripe > 5
    ann = BerryAnnotation(0, "red_1", 2, (0, 0, 1, 1), None, 1.0, 1.0, 1, 1, {}, True)
    assert "ripeness" not in annotation_record(ann, a.berries[0]) and annotation_record(ann, b.berries[0])["ripeness"] == b.berries[0].ripeness
    # rendered with gl: the berries' flesh moves towards the ramp's colour, nothing else changes
    import dataclasses

    plant = generate_plant(PlantConfig(), plant_rng(1, 3), 3)
    red = dataclasses.replace(plant, berries=tuple(dataclasses.replace(x, ripeness=6.0) for x in plant.berries))  # all red_2
    cam = CameraConfig(image_size=256).at(0.2, 0.3)
    light = Lighting((0.3, 0.2, 0.93), (1.0, 1.0, 1.0), 0.6, 0.5, 0.0)
    with Scene(SceneConfig(renderer="gl", noise_sigma=0.0)) as sc:
        sc.set_plant(plant)
        r0 = sc.render(cam, np.random.default_rng(0), light)
        sc.set_plant(red)
        r1 = sc.render(cam, np.random.default_rng(0), light)
    assert np.array_equal(r0.seg, r1.seg)
    berry = r0.berry_mask >= 0
    assert np.array_equal(r0.rgb[~berry], r1.rgb[~berry])
    unripe = np.isin(r0.berry_mask, [x.berry_id for x in plant.berries if STAGES[x.stage].label == "unripe"])
    assert unripe.sum() > 20
    g = lambda im: float(im[unripe][:, 1].astype(int).mean())  # noqa: E731 - green falls as they redden
    assert g(r1.rgb) < g(r0.rgb) - 30


BEDS = {"bed.neighbours": 2, "bed.spacing": [0.3, 0.35], "bed.jitter": 0.02, "bed.beds": 1,
        "bed.bed_pitch": [1.1, 1.3], "bed.wrinkles": [0.01, 0.02]}


def test_other_beds_are_drawn_after_the_row_and_planted_like_it():
    """``bed.beds`` lays beds beside the plant's, ``bed_pitch`` apart, each with a row of plants as its own
    (drawn after the row: the row and its look are what they were); the bed's record names them."""
    r = Recipe().override(**ROW)
    more = r.override(**{"bed.beds": 2, "bed.bed_pitch": [1.0, 1.2]})
    row, look = plant_world(r, 3, cull=False)
    rows, looks = plant_world(more, 3, cull=False)
    assert rows.crowns[:len(row.crowns)] == row.crowns and (look.mulch, look.wrinkles) == (looks.mulch, looks.wrinkles)
    ys = sorted(looks.beds)
    assert len(ys) == 4 and 1.0 <= ys[2] <= 1.2 and 2.0 <= ys[3] <= 2.4 and -1.2 <= ys[1] <= -1.0
    for y in ys:  # each bed its row of 2 * neighbours + 1 plants
        on = [c for c in rows.crowns if abs(c[1] - y) < 0.1]
        assert len(on) == 5 and all(abs(c[1] - y) <= 0.02 + 1e-9 for c in on)
    assert len(rows.crowns) == 25 and looks.to_json()["beds"] == [round(y, 4) for y in looks.beds]
    assert "beds" not in look.to_json()
    with pytest.raises(RecipeError, match="bed.beds"):
        Recipe().override(**{"bed.beds": 3})
    with pytest.raises(RecipeError, match="bed_pitch"):
        Recipe().override(**{"bed.beds": 1, "bed.bed_pitch": [0.6, 1.0], "scene.bed_width": 0.5})


def test_a_world_built_for_its_views_renders_what_every_plant_renders():
    """With ``cull`` (collect's), only the neighbours that a plant's views can see or be shadowed by are
    built: fewer plants, the same images bit for bit (gl, shadows on, low suns)."""
    from berrydata.bed import seen_or_shadowed
    from berrydata.scene import Scene

    r = Recipe().override(**{**BEDS, "scene.renderer": "gl", "camera.image_size": 128, "dataset.num_views": 3,
                             "camera.distance": [0.3, 0.6], "camera.fov_deg": 60.0, "workspace.phi_max": 0.3,
                             "scene.light_elevation_deg": [35.0, 70.0], "plant.runner_count": [1.0, 0.0]})
    fewer = 0
    with Scene(r.scene, leaflet_size=r.plant.leaflet_size) as sc:
        for pid in range(3):
            images = {}
            for cull in (True, False):
                plant, look = plant_world(r, pid, cull=cull)
                if cull:
                    fewer += len(plant.crowns) < 15
                sc.set_plant(plant, look)
                images[cull] = [sc.render(view_camera(r, pid, v, rng), rng).rgb
                                for v in range(3) for rng in [view_rng(r.dataset.seed, pid, v)]]
            assert all(np.array_equal(a, b) for a, b in zip(images[True], images[False])), pid
    assert fewer >= 1
    cam = CameraConfig().at(0.0, 0.0)  # from 0.35 m above the origin: a box 2 m away is not seen...
    lo, hi = np.array([[2.0, -0.1, 0.0], [-0.1, -0.1, 0.0]]), np.array([[2.2, 0.1, 0.3], [0.1, 0.1, 0.3]])
    assert seen_or_shadowed([cam], [(0.0, 0.0, 1.0)], lo, hi, -0.1).tolist() == [False, True]
    # ...but its shadow is, under a sun low on the far side
    assert seen_or_shadowed([cam], [(0.96, 0.0, 0.28)], lo, hi, -0.1).tolist() == [True, True]


def test_runners_are_drawn_last_lie_on_the_bed_and_end_in_a_daughter_plant():
    from berrydata.mesh import berry_world_mesh, plant_static_mesh
    from berrydata.plant import plant_bounds

    base, cfg = PlantConfig(), PlantConfig(runner_count=(3.0, 0.0), runner_length=(0.2, 0.4))
    for pid in range(4):
        a, p = generate_plant(base, plant_rng(0, pid), pid), generate_plant(cfg, plant_rng(0, pid), pid)
        assert a.runners == () and len(p.runners) == 3
        assert [x.center for x in a.berries] == [x.center for x in p.berries]
        n = len(a.leaf_stems)
        assert all(np.array_equal(x.path, y.path) for x, y in zip(a.leaf_stems, p.leaf_stems[:n]))
        assert 6 <= len(p.leaf_stems) - n <= 12  # two to four small leaves at each runner's end
        for path in p.runners:
            reach = np.hypot(*path[-1, :2])
            assert 0.2 * 0.6 <= reach <= 0.4 + 0.015 and np.hypot(*path[0, :2]) < 0.02
            assert path[:, 2].max() <= 0.06 and path[-4:, 2].max() <= 0.0031  # arches, then lies on the bed
        daughters = p.leaf_stems[n:]
        assert all(any(np.allclose(d.path[0], r[-1]) for r in p.runners) for d in daughters)
        assert all(max(lf[3] for lf in d.leaflets) < 0.35 for d in daughters)
        # the bounds hold every vertex built
        lo, hi = plant_bounds(p, cfg.leaflet_size)
        v = np.vstack([plant_static_mesh(p, cfg.leaflet_size).vertices] + [berry_world_mesh(b).vertices for b in p.berries])
        assert (v >= lo).all() and (v <= hi).all()
        row = plant_row([p, p], [(0.0, 0.0), (0.5, 0.1)])
        assert len(row.runners) == 6 and np.allclose(row.runners[3], p.runners[0] + (0.5, 0.1, 0.0))
    tab = PlantConfig(runner_count=(6.0, 0.0), runner_length=(0.3, 0.45), hang_beyond=0.1)
    falls = [r for pid in range(3) for r in generate_plant(tab, plant_rng(0, pid), pid).runners if abs(r[-1, 1]) > 0.15]
    assert falls and all(r[-1, 2] < -0.05 for r in falls)  # over a tabletop's edge and down
    with pytest.raises(RecipeError, match="runner_count"):
        PlantConfig(runner_count=(-1.0, 0.0))


def test_white_berries_are_full_grown_green_berries_drawn_after_the_others():
    from berrydata.plant import GREEN_STAGES, STAGES

    base, cfg = PlantConfig(), PlantConfig(white_count=(3.0, 0.0), white_scale=(0.8, 0.95))
    assert PlantConfig(white_count=(0.0, 0.0)) == base
    extra = []
    for pid in range(6):
        a, p = generate_plant(base, plant_rng(0, pid), pid), generate_plant(cfg, plant_rng(0, pid), pid)
        n = len(a.berries)
        assert [(x.stage, x.center, x.radius) for x in a.berries] == [(x.stage, x.center, x.radius) for x in p.berries[:n]]
        assert 1 <= len(p.berries) - n <= 3  # three drawn, each placed unless it found no room
        assert all(x.stage == GREEN_STAGES[0] for x in p.berries[n:])
        extra += [x.radius for x in p.berries[n:]]
    small = [x.radius for pid in range(6) for x in generate_plant(base, plant_rng(0, pid), pid).berries
             if x.stage == GREEN_STAGES[0]]
    assert STAGES[GREEN_STAGES[0]].label == "unripe"
    # scale = gain * U(0.8, 0.95) + N(0, noise): about three times a small green berry's U(0.1, 0.3)
    assert min(extra) > max(small) and np.median(extra) > 2.5 * np.median(small)
    for bad in ({"white_count": (-1.0, 0.0)}, {"white_scale": (0.9, 0.5)}, {"white_scale": (0.0, 0.5)}):
        with pytest.raises(RecipeError, match="white_"):
            PlantConfig(**bad)


def test_a_field_of_view_range_draws_each_views_lens_last():
    fixed = CameraConfig(distance=(0.5, 1.0), aspect=(0.8, 1.2))
    wide = CameraConfig(distance=(0.5, 1.0), aspect=(0.8, 1.2), fov=(45.0, 80.0))
    assert CameraConfig(fov=(60.0, 70.0)).varies
    fovs = []
    for seed in range(20):
        a, b = fixed.view(0.1, 0.2, np.random.default_rng(seed)), wide.view(0.1, 0.2, np.random.default_rng(seed))
        assert (a.config.radius, a.config.target, a.aspect) == (b.config.radius, b.config.target, b.aspect)
        assert 45.0 <= b.config.fov_deg <= 80.0 and b.config.fov is None
        assert math.isclose(b.K[0, 0], 208 / math.tan(math.radians(b.config.fov_deg) / 2))
        fovs.append(b.config.fov_deg)
    assert max(fovs) - min(fovs) > 15
    with pytest.raises(RecipeError, match="fov"):
        CameraConfig(fov=(80.0, 45.0))
