"""Annotation geometry against real renders (both backends: pybullet's TinyRenderer and OpenGL) and
against brute force."""

import math
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from berrydata import annotate
from berrydata.annotate import (AnnotateConfig, BerryVisibility, annotate_view, berry_visibility, rasterize_triangles,
                                sphere_boxes)
from berrydata.camera import CameraConfig
from berrydata.plant import LeafStem, Plant, PlantConfig, generate_plant
from berrydata.scene import Body, Scene, SceneConfig
from berrydata.seeds import plant_rng, view_rng


@pytest.fixture(scope="module", params=["tiny", "gl"])
def scene(request):
    s = Scene(SceneConfig(renderer=request.param, shadows=False, noise_sigma=0.0))
    assert s.renderer == request.param
    yield s
    s.close()


def test_sphere_box_matches_brute_force_projection():
    rng = np.random.default_rng(0)
    K = CameraConfig().at(0, 0).K
    for _ in range(50):
        c = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.06, 0.5)])
        r = rng.uniform(0.005, 0.04)
        box, ok = sphere_boxes(c[None], np.array([r]), K)
        assert ok[0]
        # sample the sphere densely: the projected extremes approach the box from inside
        d = rng.normal(size=(200000, 3))
        p = c + r * d / np.linalg.norm(d, axis=1, keepdims=True)
        u = K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]
        v = K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]
        brute = np.array([u.min(), v.min(), u.max(), v.max()])
        assert np.abs(brute - box[0]).max() < 0.05
        naive = c[0] / c[2] * K[0, 0] + K[0, 2] - K[0, 0] * r / c[2]
        if abs(c[0] / c[2]) > 0.3:  # off axis the naive centre +- f r / z box is wrong
            assert abs(naive - box[0, 0]) > abs(brute[0] - box[0, 0])


def test_sphere_box_is_invalid_behind_the_camera():
    K = CameraConfig().at(0, 0).K
    _, ok = sphere_boxes(np.array([[0, 0, 0.01], [0, 0, -1.0], [0, 0, 1.0]]), np.array([0.02, 0.02, 0.02]), K)
    assert ok.tolist() == [False, False, True]


def test_rasterize_triangles_uses_pixel_centres():
    rng = np.random.default_rng(1)
    for _ in range(20):
        tri = rng.uniform(-3, 23, size=(3, 3, 2))
        got = rasterize_triangles(tri, (0, 0, 20, 20))
        yy, xx = np.mgrid[0:20, 0:20] + 0.5
        want = np.zeros((20, 20), bool)
        for a, b, c in tri:
            def e(p, q):
                return (q[0] - p[0]) * (yy - p[1]) - (q[1] - p[1]) * (xx - p[0])
            e0, e1, e2 = e(a, b), e(b, c), e(c, a)
            want |= ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
        assert (got == want).all()




def test_rle_of_a_window_equals_the_rle_of_the_whole_mask():
    from berrydata.annotate import encode_rle, encode_rle_window

    rng = np.random.default_rng(0)
    for _ in range(500):
        h, w = (int(x) for x in rng.integers(1, 30, 2))
        c0, c1 = sorted(int(x) for x in rng.integers(0, w + 1, 2))
        r0, r1 = sorted(int(x) for x in rng.integers(0, h + 1, 2))
        part = rng.random((r1 - r0, c1 - c0)) < rng.choice([0.0, 0.3, 0.9, 1.0])  # empty, sparse, dense, full
        full = np.zeros((h, w), bool)
        full[r0:r1, c0:c1] = part
        assert encode_rle_window(part, (c0, r0, c1, r1), w, h) == encode_rle(full)

def test_closed_silhouette_of_one_winding_equals_every_face():
    """A berry's silhouette from the faces of one image winding (``closed=True``) is the mask of all
    its faces, pixel for pixel: berries of every stage, shape and size, seen from far, close and from
    every side (pixel centres on shared edges included)."""
    from berrydata.mesh import berry_world_mesh

    rng = np.random.default_rng(3)
    cfg = PlantConfig(berry_elongation=(1.0, 1.6), scale_noise=0.1)
    berries = [b for pid in range(2) for b in generate_plant(cfg, plant_rng(0, pid), pid).berries]
    compared = 0
    for i, b in enumerate(berries):
        m = berry_world_mesh(b)
        for k in range(3):
            dist = rng.uniform(1.5, 3.0) * b.radius if k == 0 else rng.uniform(0.15, 0.6)  # one close view
            target = tuple(float(x) for x in np.asarray(b.center) + rng.uniform(-1, 1, 3) * b.radius)
            cam = replace(CameraConfig(), radius=float(dist), target=target).at(
                rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 2.5))  # from above, the side and below
            uv, _ = cam.project(np.asarray(m.vertices))
            lo, hi = np.floor(uv.min(0)).astype(int) - 2, np.ceil(uv.max(0)).astype(int) + 2
            window = (int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1]))
            every = annotate.silhouette_mask(m.vertices, m.faces, cam, window)
            half = annotate.silhouette_mask(m.vertices, m.faces, cam, window, closed=True)
            assert np.array_equal(every, half), (i, k)
            compared += int(every.sum() > 20)
    assert compared > 40

def _sphere_views(n, rng):
    """Spheres all over the image, near its edges, and close to the camera."""
    cfg = CameraConfig()
    out = []
    while len(out) < n:
        theta, phi = rng.uniform(-math.pi, math.pi), rng.uniform(0, 1.2)
        cam = cfg.at(theta, phi)
        r = rng.uniform(0.008, 0.04)
        depth = rng.uniform(0.08, 0.45) if len(out) % 3 else rng.uniform(0.06, 0.12)  # every third close
        # aim at a random pixel, including the image's borders
        u, v = rng.uniform(-10, 426, size=2)
        ray = np.linalg.inv(cam.K) @ np.array([u, v, 1.0])
        c_cam = ray / ray[2] * depth
        if c_cam[2] <= r * 1.5:
            continue
        c_world = cam.rotation.T @ c_cam + cam.position
        out.append((cam, c_world, r))
    return out


@pytest.mark.slow
def test_sphere_box_equals_rendered_mask_within_one_pixel(scene):
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=1.0)  # finely tessellated, unlike pybullet's
    rng = np.random.default_rng(7)
    checked = edge_cases = 0
    for cam, c, r in _sphere_views(40, rng):
        m = trimesh.Trimesh(sphere.vertices * r + c, sphere.faces, process=False)
        m.visual = trimesh.visual.TextureVisuals(uv=np.zeros((len(m.vertices), 2)))
        (body,) = scene.set_bodies([Body(m, "dirt")])
        render = scene.render(cam, np.random.default_rng(0))
        ys, xs = np.nonzero(render.seg == body)
        W, H = cam.size
        box, in_frame = annotate.image_sphere_boxes(cam.to_camera(c[None]), np.array([r]), cam.K, W, H)
        b = box[0]
        if len(xs) == 0:
            assert not in_frame[0] or min(b[2] - b[0], b[3] - b[1]) < 1.0  # out of frame, or a sliver
            continue
        assert in_frame[0]
        mask_box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
        assert np.abs(mask_box - b).max() <= 1.0, (mask_box, b)
        checked += 1
        edge_cases += bool((b[0] == 0) | (b[1] == 0) | (b[2] == W) | (b[3] == H))
    assert checked >= 25 and edge_cases >= 3


def _hidden_berry_plant(with_leaf: bool) -> Plant:
    base = generate_plant(PlantConfig(), np.random.default_rng(0))
    b = base.berries[0]
    berry = replace(b, berry_id=0, center=(0.1, 0.0, b.radius), stem=np.array([[0, 0, 0.04], [0, 0.01, 0.04]]))  # stem kept clear
    leaf = ()
    if with_leaf:
        # a big leaflet lying flat 6 cm above the berry, centred over it
        path = np.array([[0.0, 0.0, 0.04], [0.03, 0.0, 0.06], [0.05, 0.0, 0.07]])
        leaf = (LeafStem(path, ((0.0, 0.0, 0.0, 1.0), (math.pi / 2, 0.0, 0.0, 0.3), (-math.pi / 2, 0.0, 0.0, 0.3)),
                         (0.05, 0.05, 0.05)),)
    return Plant(0, (berry,), leaf, 0.04)


def test_hidden_berry_is_rejected_and_unoccluded_is_kept(scene):
    cam = CameraConfig().at(0.0, 0.3)  # above the berry, looking down at the plant
    cfg = AnnotateConfig(min_visible_pixels=0)
    results = {}
    for with_leaf in (False, True):
        plant = _hidden_berry_plant(with_leaf)
        scene.set_plant(plant)
        render = scene.render(cam, np.random.default_rng(0))
        (a,) = annotate_view(plant, cam, render.rgb, render.berry_mask, scene.berry_meshes, cfg)
        results[with_leaf] = a
    assert results[False].visible_fraction >= 0.95 and results[False].keep
    assert results[True].visible_fraction <= 0.02 and not results[True].keep
    # the default leaves berries with no visible pixel out altogether
    plant = _hidden_berry_plant(True)
    scene.set_plant(plant)
    render = scene.render(cam, np.random.default_rng(0))
    anns = annotate_view(plant, cam, render.rgb, render.berry_mask, scene.berry_meshes, AnnotateConfig())
    assert anns == [] or not anns[0].keep


@pytest.mark.parametrize("stage", range(7))
def test_unoccluded_berry_of_every_stage_is_fully_visible_and_in_its_hue_range(scene, stage):
    """One berry alone on the bed, seen from its side: visible_fraction ~1 and a positive hue fraction."""
    base = generate_plant(PlantConfig(), np.random.default_rng(5)).berries[0]
    radius = 0.008 if stage == 6 else 0.016
    berry = replace(base, berry_id=0, stage=stage, radius=radius, center=(0.12, 0.05, radius),
                    stem=np.array([[0, 0, 0.04], [0, 0.01, 0.04]]))
    plant = Plant(0, (berry,), (), 0.04)
    scene.set_plant(plant)
    cam = CameraConfig().at(math.atan2(0.05, 0.12), 0.9)
    render = scene.render(cam, np.random.default_rng(0))
    (a,) = annotate_view(plant, cam, render.rgb, render.berry_mask, scene.berry_meshes, AnnotateConfig())
    assert a.visible_fraction >= 0.95
    assert a.silhouette_pixels >= a.visible_pixels
    assert a.hue_fraction > 0.15
    assert a.keep


def test_amodal_box_is_the_whole_berry_s_holding_the_visible_box(scene):
    """``bbox = "amodal"``: the tight box of the berry's unoccluded silhouette, its hidden parts too."""
    plant = generate_plant(PlantConfig(), plant_rng(0, 2), 2)
    scene.set_plant(plant)
    grown = whole = 0
    for view_id in range(4):
        rng = view_rng(0, 2, view_id)
        cam = CameraConfig().at(*rng.uniform((-math.pi, 0.2), (math.pi, 1.0)))
        render = scene.render(cam, rng)
        for a in annotate_view(plant, cam, render.rgb, render.berry_mask, scene.berry_meshes, AnnotateConfig()):
            assert a.bbox_amodal is not None and a.bbox_visible is not None
            v, m, s = a.bbox_visible, a.bbox_amodal, a.bbox_sphere
            assert m[0] <= v[0] + 1 and m[1] <= v[1] + 1 and m[2] >= v[2] - 1 and m[3] >= v[3] - 1  # holds it (edge pixels)
            assert m[0] >= max(s[0], 0) - 1 and m[2] <= s[2] + 1 and m[1] >= max(s[1], 0) - 1 and m[3] <= s[3] + 1
            area = (m[2] - m[0]) * (m[3] - m[1])
            assert area >= a.silhouette_pixels  # the silhouette fills part of its own box
            if a.visible_fraction < 0.6:
                grown += area > (v[2] - v[0]) * (v[3] - v[1]) * 1.2
            elif a.visible_fraction > 0.98:
                whole += abs(area / ((v[2] - v[0]) * (v[3] - v[1])) - 1) < 0.15
    assert grown and whole  # a berry half hidden gets a larger box; an unoccluded one the same box


def test_berry_visibility_is_annotate_views_exact_visibility(scene):
    """berryrl's truth oracle and the dataset measure visibility alike: same berries, fractions, pixels, boxes."""
    plant = generate_plant(PlantConfig(), plant_rng(0, 1), 1)
    scene.set_plant(plant)
    for view_id in range(3):
        rng = view_rng(0, 1, view_id)
        cam = CameraConfig().at(*rng.uniform((-math.pi, 0.2), (math.pi, 1.0)))
        render = scene.render(cam, rng)
        anns = annotate_view(plant, cam, render.rgb, render.berry_mask, scene.berry_meshes, AnnotateConfig())
        for category in (None, 2):
            vis = berry_visibility(plant, cam, render.berry_mask, scene.berry_meshes, category)
            want = [BerryVisibility(a.berry_id, a.visible_fraction, a.visible_pixels, a.bbox_visible)
                    for a in anns if category is None or a.category_id == category]
            assert vis == want
            assert all(isinstance(v, BerryVisibility) and v.visible_pixels >= 1 for v in vis)
        assert anns
