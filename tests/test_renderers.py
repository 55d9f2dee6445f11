"""The two rendering backends: the OpenGL one (llvmpipe here) against TinyRenderer, its pixel rule,
its determinism and its resources; choosing a backend and the errors of a bad choice."""

import json
import os
import subprocess
import sys
from dataclasses import replace

import cv2
import numpy as np
import pytest
import trimesh

from berrydata.annotate import AnnotateConfig, annotate_view
from berrydata.camera import CameraConfig, Workspace
from berrydata.collect import collect, merge
from berrydata.errors import DatasetError
from berrydata.plant import PlantConfig, generate_plant
from berrydata.scene import Body, Lighting, Scene, SceneConfig
from berrydata.seeds import plant_rng, view_rng

from .conftest import tiny_recipe

MIN_AREA = 40  # px: a berry this visible in one backend is visible in the other


def _pair(**kw):
    cfg = SceneConfig(**kw)
    return Scene(replace(cfg, renderer="tiny")), Scene(replace(cfg, renderer="gl"))


@pytest.mark.slow
def test_gl_agrees_with_tinyrenderer_on_seeded_plants_and_views():
    """50 views (10 plants x 5) at 416 px with shadows: masks, visibility, keep decisions, boxes."""
    tiny, gl = _pair()
    cam_cfg, plant_cfg = CameraConfig(), PlantConfig()
    cfg = AnnotateConfig(min_visible_pixels=0)
    ious, keep_same, keep_all, views = [], 0, 0, 0
    hue_agree = []
    rgb_diff = []
    try:
        for pid in range(10):
            plant = generate_plant(plant_cfg, plant_rng(11, pid), pid)
            tiny.set_plant(plant)
            gl.set_plant(plant)
            for v in range(5):
                rng = view_rng(11, pid, v)
                th, ph = Workspace().sample(rng, 1)[0]
                cam = cam_cfg.at(th, ph)
                light = Lighting.sample(tiny.config, rng)
                rt = tiny.render(cam, np.random.default_rng(v), light)
                rg = gl.render(cam, np.random.default_rng(v), light)
                rgb_diff.append(np.abs(rt.rgb.astype(int) - rg.rgb.astype(int)).mean())
                at = {a.berry_id: a for a in annotate_view(plant, cam, rt.rgb, rt.berry_mask, tiny.berry_meshes, cfg)}
                ag = {a.berry_id: a for a in annotate_view(plant, cam, rg.rgb, rg.berry_mask, gl.berry_meshes, cfg)}
                assert set(at) == set(ag)  # in frame: geometry only
                for b in at:
                    # boxes come from geometry, not from the renderer
                    assert at[b].bbox_sphere == ag[b].bbox_sphere
                    assert at[b].silhouette_pixels == ag[b].silhouette_pixels
                    if max(at[b].visible_pixels, ag[b].visible_pixels) >= MIN_AREA:
                        assert min(at[b].visible_pixels, ag[b].visible_pixels) > 0, (pid, v, b)
                    mt, mg = rt.berry_mask == b, rg.berry_mask == b
                    if mt.sum() >= 200:
                        ious.append((mt & mg).sum() / (mt | mg).sum())
                    keep_all += 1
                    keep_same += at[b].keep == ag[b].keep
                    hue_agree.append((ag[b].hue_fraction >= AnnotateConfig().min_hue)
                                     == (ag[b].visible_fraction >= AnnotateConfig().min_visible))
                views += 1
    finally:
        tiny.close()
        gl.close()
    assert views == 50 and len(ious) >= 40
    assert min(ious) >= 0.95, sorted(ious)[:5]
    assert keep_same / keep_all >= 0.97, (keep_same, keep_all)
    assert np.mean(hue_agree) >= 0.95, np.mean(hue_agree)
    assert np.median(rgb_diff) < 3.0  # the same lighting model: mean |difference| of a few grey levels


@pytest.mark.parametrize("renderer", ["gl", "tiny"])
def test_a_camera_facing_quad_lights_exactly_the_pixels_whose_centres_it_covers(renderer):
    """A quad seen straight down, edges at fractional pixels: the pixels of camera.py's convention."""
    cam = CameraConfig(image_size=64, radius=0.35).at(0.0, 0.0)  # straight down on the origin
    K, R, C = cam.K, cam.rotation, cam.position
    depth = 0.2  # metres in front of the camera
    x0, x1, y0, y1 = 10.3, 40.8, 7.6, 29.2  # pixels (continuous), none on a pixel centre

    def world(u, v):
        ray = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0]) * depth
        return R.T @ ray + C

    V = np.array([world(x0, y0), world(x1, y0), world(x1, y1), world(x0, y1)])
    quad = trimesh.Trimesh(V, [[0, 2, 1], [0, 3, 2]] if np.dot(np.cross(V[1] - V[0], V[2] - V[0]), C - V[0]) < 0
                           else [[0, 1, 2], [0, 2, 3]], process=False)
    quad.visual = trimesh.visual.TextureVisuals(uv=np.zeros((4, 2)))
    with Scene(SceneConfig(renderer=renderer, shadows=False, noise_sigma=0.0)) as scene:
        (body,) = scene.set_bodies([Body(quad, "dirt")])
        got = scene.render(cam, np.random.default_rng(0)).seg == body
    cols, rows = np.arange(64) + 0.5, np.arange(64) + 0.5
    want = ((rows[:, None] > y0) & (rows[:, None] < y1)) & ((cols[None, :] > x0) & (cols[None, :] < x1))
    assert got.sum() == want.sum() == 31 * 21  # columns 10..40, rows 8..28
    assert np.array_equal(got, want)


def test_gl_releases_and_reproduces_across_plants():
    """Plant A, then B, then A again in one context: A's bytes exactly; no GL object left behind."""
    cfg = SceneConfig(renderer="gl")
    pc = PlantConfig()
    a, b = generate_plant(pc, plant_rng(3, 0), 0), generate_plant(pc, plant_rng(3, 1), 1)
    cam = CameraConfig(image_size=128).at(0.4, 0.7)
    light = Lighting.sample(cfg, np.random.default_rng(1))
    with Scene(cfg) as scene:
        ctx = scene.backend.ctx
        import moderngl

        scene.set_plant(a)
        first = scene.render(cam, np.random.default_rng(0), light)
        a_objects = [vao for vao, _ in scene.backend._parts]
        a_objects += [o for _, _, bufs, *_ in scene.backend._bodies for o in bufs]
        a_objects += [scene.backend._depth[0], *scene.backend._depth[1]]  # the sun's pass: its vao and buffers
        scene.set_plant(b)
        other = scene.render(cam, np.random.default_rng(0), light)
        assert all(isinstance(o.mglo, moderngl.InvalidObject) for o in a_objects)  # A's buffers are released
        target = scene.backend._target(128, 128)
        scene.render(CameraConfig(image_size=64).at(0.4, 0.7), np.random.default_rng(0), light)
        assert all(isinstance(o.mglo, moderngl.InvalidObject) for o in target)  # one framebuffer size at a time
        assert len(scene.backend._targets) == 1 and ctx is scene.backend.ctx
        scene.set_plant(a)
        again = scene.render(cam, np.random.default_rng(0), light)
        assert scene.info["backend"] == "gl" and scene.info["renderer"]
    assert not np.array_equal(first.rgb, other.rgb)
    assert np.array_equal(first.rgb, again.rgb) and np.array_equal(first.seg, again.seg)


def test_gl_frames_are_the_same_in_another_process():
    cfg = SceneConfig(renderer="gl")
    plant = generate_plant(PlantConfig(), plant_rng(0, 4), 4)
    cam = CameraConfig(image_size=96).at(-1.0, 0.5)
    light = Lighting.sample(cfg, np.random.default_rng(2))
    with Scene(cfg) as scene:
        scene.set_plant(plant)
        here = scene.render(cam, np.random.default_rng(5), light)
    code = ("import numpy as np, sys\nfrom berrydata.scene import Scene, SceneConfig, Lighting\n"
            "from berrydata.camera import CameraConfig\nfrom berrydata.seeds import plant_rng\n"
            "from berrydata.plant import PlantConfig, generate_plant\n"
            "cfg = SceneConfig(renderer='gl')\ns = Scene(cfg)\n"
            "s.set_plant(generate_plant(PlantConfig(), plant_rng(0, 4), 4))\n"
            "r = s.render(CameraConfig(image_size=96).at(-1.0, 0.5), np.random.default_rng(5), "
            "Lighting.sample(cfg, np.random.default_rng(2)))\n"
            "sys.stdout.buffer.write(r.rgb.tobytes() + r.seg.tobytes())\n")
    env = {**os.environ, "LP_NUM_THREADS": "1"}  # another number of render threads, too
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, env=env, check=True).stdout
    assert out == here.rgb.tobytes() + here.seg.tobytes()


@pytest.mark.slow
def test_tiny_collections_are_the_same_for_any_workers(tmp_path):
    r = tiny_recipe(**{"scene.renderer": "tiny", "dataset.num_plants": 3, "dataset.num_views": 2,
                       "camera.image_size": 96})
    m1 = collect(r, tmp_path / "w1", workers=1)
    collect(r, tmp_path / "w2", workers=2)
    assert m1["renderer"] == {"backend": "tiny"}
    files = sorted(p.relative_to(tmp_path / "w1") for p in (tmp_path / "w1").rglob("*") if p.is_file())
    for f in files:
        assert (tmp_path / "w1" / f).read_bytes() == (tmp_path / "w2" / f).read_bytes(), f


def test_manifest_records_the_gl_renderer(tiny_dataset):
    _, manifest = tiny_dataset
    r = manifest["renderer"]
    assert r["backend"] == "gl" and r["vendor"] and r["renderer"] and r["version"]  # auto on this machine
    assert manifest["recipe"]["scene"]["renderer"] == "auto"


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "berrydata.cli", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})})


NO_EGL = {"GLCONTEXT_LINUX_LIBEGL": "/nonexistent/libEGL.so.1"}  # glcontext's own override: no EGL here


def test_gl_without_a_context_is_one_line_and_nothing_written(tmp_path):
    out = tmp_path / "ds"
    p = _cli("collect", "--out", str(out), "--plants", "1", "--views", "1", "--renderer", "gl", "--quiet", env=NO_EGL)
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "OpenGL" in lines[0], p.stderr
    assert not out.exists()
    p = _cli("collect", "--out", str(out), "--renderer", "egl")
    assert p.returncode == 2 and "egl" in p.stderr


@pytest.mark.slow
def test_auto_falls_back_to_tiny_and_says_so(tmp_path):
    out = tmp_path / "ds"
    p = _cli("collect", "--out", str(out), "--plants", "1", "--views", "1", "--image-size", "64", "--quiet",
             env=NO_EGL)
    assert p.returncode == 0, p.stderr
    assert "renderer: tiny" in p.stderr
    assert json.loads((out / "dataset.json").read_text())["renderer"] == {"backend": "tiny"}


@pytest.mark.slow
def test_shards_or_a_resume_of_another_renderer_are_refused(tmp_path, monkeypatch):
    base = {"dataset.num_plants": 2, "dataset.num_views": 1, "camera.image_size": 64,
            "dataset.splits": {"train": 1.0}}
    collect(tiny_recipe(**base, **{"scene.renderer": "tiny"}), tmp_path / "s0", shard=(0, 2))
    collect(tiny_recipe(**base, **{"scene.renderer": "tiny"}), tmp_path / "s1", shard=(1, 2))
    collect(tiny_recipe(**base, **{"scene.renderer": "gl"}), tmp_path / "g1", shard=(1, 2))
    # same recipe text ("tiny" vs "gl" differ in it), so compare renderers of "auto" shards as well:
    with pytest.raises(DatasetError, match="recipe|renderer"):
        merge(tmp_path / "m", [tmp_path / "s0", tmp_path / "g1"])
    manifest = merge(tmp_path / "ok", [tmp_path / "s0", tmp_path / "s1"])
    assert manifest["renderer"] == {"backend": "tiny"}
    # an auto shard rendered by gl and one rendered by tiny: the recipes are equal, the renderers are not
    m = json.loads((tmp_path / "g1" / "dataset.json").read_text())
    auto_recipe = tiny_recipe(**base)
    m["recipe"] = auto_recipe.to_dict()
    (tmp_path / "g1" / "dataset.json").write_text(json.dumps(m))
    m0 = json.loads((tmp_path / "s0" / "dataset.json").read_text())
    m0["recipe"] = auto_recipe.to_dict()
    (tmp_path / "s0" / "dataset.json").write_text(json.dumps(m0))
    with pytest.raises(DatasetError, match="one renderer"):
        merge(tmp_path / "m2", [tmp_path / "s0", tmp_path / "g1"])
    # an unfinished gl collection is not resumed by tiny
    part = tmp_path / "part"
    m = json.loads((tmp_path / "g1" / "dataset.json").read_text())
    part.mkdir()
    (part / "dataset.json").write_text(json.dumps({**m, "complete": False, "shard": None}))
    monkeypatch.setenv(*next(iter(NO_EGL.items())))  # auto resolves to tiny now
    with pytest.raises(DatasetError, match="rendered by gl"):
        collect(auto_recipe, part)
    assert sorted(p.name for p in part.iterdir()) == ["dataset.json"]  # nothing written


def test_environment_runs_on_either_renderer():
    import gymnasium as gym

    import berryrl  # noqa: F401 - registers the environment

    obs = {}
    for renderer in ("gl", "tiny"):
        env = gym.make("berryrl/Viewpoint-v0", oracle="truth", image_size=32, render_size=96, renderer=renderer)
        o, info = env.reset(seed=3, options={"plant_id": 7})
        o2, r, *_ = env.step(np.array([0.5, 0.5], np.float32))
        assert env.unwrapped.scene.renderer == renderer
        obs[renderer] = (o["image"], info["confidence"], r)
        env.close()
    assert obs["gl"][0].shape == obs["tiny"][0].shape
    assert abs(obs["gl"][1] - obs["tiny"][1]) < 0.05
    assert np.abs(obs["gl"][0].astype(int) - obs["tiny"][0].astype(int)).mean() < 4
    with pytest.raises(Exception, match="renderer"):
        gym.make("berryrl/Viewpoint-v0", oracle="truth", renderer="vulkan")


def test_show_draws_a_gl_dataset(tmp_path, tiny_dataset):
    ds, _ = tiny_dataset
    p = _cli("show", str(ds), "--out", str(tmp_path / "sheet.png"), "--n", "2")
    assert p.returncode == 0, p.stderr
    img = cv2.imread(str(tmp_path / "sheet.png"))
    assert img is not None and img.std() > 10


def test_compare_renderers_writes_a_sheet_and_reports_agreement(tmp_path):
    out = tmp_path / "cmp.png"
    p = _cli("compare-renderers", "--views", "2", "--out", str(out))
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("plant")]
    assert len(lines) == 2 and all("ids agree" in ln for ln in lines)
    img = cv2.imread(str(out))
    assert img.shape[0] == 2 * 320 and img.shape[1] == 3 * 320


def test_a_worker_whose_renderer_cannot_start_fails_its_first_task(tmp_path):
    """Not a pool that restarts a failing initializer forever: the error reaches the collection."""
    from berrydata import pool
    from berrydata.collect import PlantRenderer, _render_and_store
    from berrydata.errors import RendererError

    bad = tiny_recipe(**{"scene.renderer": "gl", "scene.gl_device": 99})  # no EGL device of CUDA device 99
    with pytest.raises(RendererError, match="CUDA device 99"):
        list(pool.imap(PlantRenderer, (bad, str(tmp_path), ["train"] * 5), _render_and_store, [0, 1], 2, inline=False))


@pytest.mark.slow
def test_a_process_that_renders_with_gl_can_then_load_torchs_compiler():
    """triton's bundled LLVM loaded after Mesa's libLLVM crashes the process; the renderer loads it first."""
    import importlib.util
    import subprocess
    import sys

    if importlib.util.find_spec("triton") is None:
        pytest.skip("triton is not installed")
    code = ("from berrydata.render_gl import gl_context; gl_context(); import torch, torch._dynamo; "
            "torch.optim.Adam([torch.zeros(1, requires_grad=True)]); print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-500:]


def test_gl_draws_the_tiles_a_view_reaches_and_the_image_is_that_of_every_tile():
    """A row of plants (the field recipe) is drawn in tiles of its wide bodies; each view draws only the
    tiles its frustum reaches and the sun's map only the casters that can shadow them. The images and
    body ids are those of drawing every tile, bit for bit, view after view (the map is redrawn when a
    view needs a caster the last map left out), and each face is in exactly one tile."""
    from berrydata import render_gl
    from berrydata.recipe import load_recipe
    from berrydata.render import plant_world, view_camera
    from berrydata.scene import scene_bodies
    from berrydata.seeds import view_rng

    r = load_recipe("field").override(**{"scene.renderer": "gl", "camera.image_size": 96})
    plant, look = plant_world(r, 2)
    bodies = scene_bodies(plant, r.plant.leaflet_size, r.scene, look)
    wide = bodies[0].mesh  # the row's leaves and stems: one body about 2 m long
    verts, faces = np.asarray(wide.vertices), np.asarray(wide.faces)
    tiles, lo, hi = render_gl._tiles(verts, faces)
    assert len(tiles) > 4 and sorted(map(tuple, np.concatenate(tiles))) == sorted(map(tuple, faces))
    for t, a, b in zip(tiles, lo, hi):  # each tile's box is its corners' box; the tile is no wider than a cell
        assert np.array_equal(a, verts[t.ravel()].min(0)) and np.array_equal(b, verts[t.ravel()].max(0))
        centres = verts[t].mean(1)[:, :2]
        assert np.all(centres.max(0) - centres.min(0) <= render_gl.TILE + 1e-9)
    drawn = []
    with Scene(r.scene, leaflet_size=r.plant.leaflet_size) as culled, \
            Scene(r.scene, leaflet_size=r.plant.leaflet_size) as whole:
        whole.backend.cull = False
        for sc in (culled, whole):
            sc.set_plant(plant, look)
        parts = int(culled.backend._casters.sum())  # the casters' tiles
        for v in range(6):
            cam = view_camera(r, 2, v, view_rng(r.dataset.seed, 2, v))
            light = Lighting.sample(r.scene, view_rng(r.dataset.seed, 2, v))
            a, b = culled.render(cam, np.random.default_rng(v), light), whole.render(cam, np.random.default_rng(v), light)
            assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.seg, b.seg), v
            assert len(whole.backend._shadow_key[1]) == parts
            drawn.append(len(culled.backend._shadow_key[1]))
        # an episode: the sun and the look-at point stay, the camera moves: the map is drawn once for the
        # first view's reach and redrawn at most once (with every caster), the images still exact
        light, maps = Lighting.sample(r.scene, np.random.default_rng(7)), []
        for theta, phi in ((0.0, 0.1), (0.3, 0.35), (-0.3, 0.3), (0.1, 0.0)):
            cam = r.camera.at(theta, phi)
            a, b = culled.render(cam, np.random.default_rng(0), light), whole.render(cam, np.random.default_rng(0), light)
            assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.seg, b.seg)
            maps.append(culled.backend._shadow_key)
        assert len({id(k) for k in maps}) <= 2
    assert min(drawn) < parts / 2  # most of the row is out of a view's reach


def test_an_overcast_sky_fills_in_fades_the_sun_and_its_shadows_and_is_drawn_last():
    """``scene.overcast``: a view's chance of cloud, drawn after the rest of its light (the sun's
    direction and colour as without it); the cloud takes direct light away, gives half back as sky fill
    and fades the shadows: under full cloud a shadowed frame is the unshadowed one, bit for bit (gl; tiny
    turns its shadows off from 0.5). The COCO image entry records the cloud, and only where there is one."""
    from berrydata.coco import image_record
    from berrydata.errors import RecipeError

    sun, cloudy = SceneConfig(), SceneConfig(overcast=1.0, cloud=(0.6, 0.9))
    for seed in range(5):
        a, b = Lighting.sample(sun, np.random.default_rng(seed)), Lighting.sample(cloudy, np.random.default_rng(seed))
        assert a.cloud == 0 and 0.6 <= b.cloud <= 0.9 and (a.direction, a.color) == (b.direction, b.color)
        assert b.ambient > a.ambient and b.diffuse < a.diffuse and b.specular <= a.specular
        assert b.ambient - a.ambient == pytest.approx(0.5 * (a.diffuse - b.diffuse))
    plant = generate_plant(PlantConfig(), plant_rng(0, 2), 2)
    cam = CameraConfig(image_size=96).at(0.5, 0.6)
    light = Lighting((0.5, 0.3, 0.81), (1.0, 1.0, 1.0), 0.5, 0.6, 0.1)
    for renderer, cloud in (("gl", 1.0), ("tiny", 0.6)):
        frames = {}
        for shadows in (True, False):
            with Scene(SceneConfig(renderer=renderer, shadows=shadows, noise_sigma=0.0)) as sc:
                sc.set_plant(plant)
                frames[shadows] = [sc.render(cam, np.random.default_rng(0), lt).rgb for lt in (light, light.clouded(cloud))]
        assert not np.array_equal(frames[True][0], frames[False][0]), renderer  # the sun casts shadows
        assert np.array_equal(frames[True][1], frames[False][1]), renderer  # the cloud's hide them
    rec = image_record(0, 0, 1, "x.jpg", cam, light)["lighting"]
    assert "cloud" not in rec and image_record(0, 0, 1, "x.jpg", cam, light.clouded(0.7))["lighting"]["cloud"] == 0.7
    for bad in ({"overcast": 1.5}, {"overcast": True}, {"cloud": (0.0, 0.5)}, {"cloud": (0.8, 0.5)}):
        with pytest.raises(RecipeError, match=next(iter(bad))):
            SceneConfig(**bad)


def test_the_probe_child_imports_the_context_alone():
    """The renderer's probe runs in a child process that imports ``berrydata.gl_context`` only: no
    meshes, no scene, no pybullet (which cost the child ~1.5 s before its context)."""
    import subprocess
    import sys

    code = ("import sys, berrydata.gl_context\n"
            "heavy = [m for m in ('trimesh', 'pybullet', 'berrydata.scene', 'berrydata.mesh', 'scipy') if m in sys.modules]\n"
            "print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    from berrydata import render_gl
    from berrydata.gl_context import gl_context, probe

    assert render_gl.gl_context is gl_context and render_gl.probe is probe  # still importable from render_gl


def test_a_renders_berry_mask_is_each_pixels_body_looked_up():
    """``Render.berry_mask``: each pixel's berry (-1 for the sky, the plant's other bodies, and bodies
    beyond the table), as a per-pixel lookup of ``berry_of_body`` gives it."""
    from berrydata.scene import Render

    rng = np.random.default_rng(3)
    seg = rng.integers(-1, 9, (17, 23)).astype(np.int32)
    berry_of_body = {2: 0, 5: 1, 7: 4, 30: 6}  # body 30 is in no pixel of this view
    r = Render(np.zeros((17, 23, 3), np.uint8), seg, berry_of_body, Lighting((0.0, 0.0, 1.0), (1.0, 1.0, 1.0), 0.5, 0.5, 0.1))
    want = np.array([[berry_of_body.get(int(b), -1) for b in row] for row in seg], np.int32)
    assert r.berry_mask.dtype == np.int32 and np.array_equal(r.berry_mask, want)
    sky = Render(np.zeros((2, 2, 3), np.uint8), np.full((2, 2), -1, np.int32), {}, r.lighting)
    assert np.array_equal(sky.berry_mask, np.full((2, 2), -1))
