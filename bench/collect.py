"""Benchmark of `berrydata collect` (not a test), both renderers side by side in one run.

    python bench/collect.py                   # ~4 minutes on 2 cores
    python bench/collect.py --paper-full      # also collects the whole paper recipe (7000 images) per renderer
    python bench/collect.py --renderers gl    # one backend only
    python bench/collect.py --renderers gl --recipes paper,field   # the field recipe beside the paper's

For each renderer (``gl``: OpenGL on headless EGL, llvmpipe on a CPU; ``tiny``: pybullet's
TinyRenderer), on the paper recipe's settings (416 px, shadows), prints figures measured in this run:
* views/s of whole collections with 1 and 2 workers and their ratio;
* the bare render time per frame (the backend's draw: shadow pass, main pass, read-back) on the
  same scenes, and the gl / tiny ratio;
* the pipeline's time per view over the bare render time, and where the rest goes (plant build and
  upload, pixel noise, annotation, JPEG encoding and writing), measured in one process;
* for gl, the bare draw with every tile of the world drawn (``GLBackend.cull = False``: the same image)
  against the default's, view by view in turn on the same scenes, and their ratio;
* the paper recipe's wall time at 2 workers: extrapolated from the measured throughput, or measured
  whole with --paper-full;
* with ``--recipes paper,NAME``: the same figures for the embedded recipe NAME (its own 416 px views),
  and its time per view over the paper recipe's, per renderer.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from berrydata import render as collect_mod  # noqa: E402 - the module that calls annotate_view, cv2, store_plant
from berrydata import scene as scene_mod  # noqa: E402
from berrydata.collect import PlantRenderer, assign_splits, collect  # noqa: E402
from berrydata.recipe import load_recipe  # noqa: E402
from berrydata.render import plant_world, view_camera  # noqa: E402
from berrydata.seeds import view_rng  # noqa: E402


def throughput(recipe, workers: int, repeats: int) -> float:
    """Median views/s of whole collections (plant building, rendering, annotation, writing)."""
    rates = []
    for _ in range(repeats):
        out = Path(tempfile.mkdtemp(prefix="berry-bench-"))
        try:
            t = time.perf_counter()
            collect(recipe, out / "ds", workers=workers)
            rates.append(recipe.dataset.num_images / (time.perf_counter() - t))
        finally:
            shutil.rmtree(out, ignore_errors=True)
    return statistics.median(rates)


@contextmanager
def _timed(owner, name: str, bucket: list):
    """Replace ``owner.name`` by a wrapper adding each call's seconds to ``bucket``."""
    real = getattr(owner, name)

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return real(*a, **k)
        finally:
            bucket.append(time.perf_counter() - t)

    setattr(owner, name, timed)
    try:
        yield
    finally:
        setattr(owner, name, real)


def breakdown(recipe) -> dict:
    """Milliseconds per view of the pipeline and of its parts, in one process, after one warm-up plant."""
    out = Path(tempfile.mkdtemp(prefix="berry-floor-"))
    parts = {k: [] for k in ("render", "set_plant", "noise", "annotate", "encode", "write")}
    try:
        for s in ("train", "val", "test"):
            (out / "images" / s).mkdir(parents=True)
        (out / "parts").mkdir()
        pr = PlantRenderer(recipe, out, assign_splits(recipe))
        pr(0)  # warm-up: context, programs, textures
        with (_timed(pr.scene.backend, "draw", parts["render"]), _timed(pr.scene, "set_plant", parts["set_plant"]),
              _timed(scene_mod, "pixel_noise", parts["noise"]), _timed(collect_mod, "annotate_view", parts["annotate"]),
              _timed(collect_mod.cv2, "imencode", parts["encode"]), _timed(collect_mod, "store_plant", parts["write"])):
            t = time.perf_counter()
            for p in range(1, recipe.dataset.num_plants):
                pr(p)
            total = time.perf_counter() - t
        pr.close()
    finally:
        shutil.rmtree(out, ignore_errors=True)
    n = len(parts["render"])
    ms = {k: 1000 * sum(v) / n for k, v in parts.items()}
    ms["pipeline"] = 1000 * total / n
    ms["other"] = ms["pipeline"] - sum(ms[k] for k in parts)
    return ms


def draw_culled_and_whole(recipe) -> tuple[float, float]:
    """Median ms of the gl draw of each view of the recipe's plants, with the tiles out of reach left
    out (the default) and with every tile drawn, the two in turn on each view."""
    from berrydata.scene import Lighting, Scene

    ts = {True: [], False: []}
    with Scene(recipe.scene, leaflet_size=recipe.plant.leaflet_size) as sc:
        for p in range(recipe.dataset.num_plants):
            sc.set_plant(*plant_world(recipe, p))
            for v in range(recipe.dataset.num_views):
                rng = view_rng(recipe.dataset.seed, p, v)
                cam, light = view_camera(recipe, p, v, rng), Lighting.sample(recipe.scene, rng)
                for cull in (True, False):
                    sc.backend.cull = cull
                    sc.backend._shadow_key = None  # each draws its own sun's map, as a new view does
                    t = time.perf_counter()
                    sc.backend.draw(cam, light)
                    ts[cull].append(time.perf_counter() - t)
    return 1000 * statistics.median(ts[True]), 1000 * statistics.median(ts[False])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=6, help="plants per throughput run")
    ap.add_argument("--views", type=int, default=20, help="views per plant (the paper recipe's 20)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per worker count (median)")
    ap.add_argument("--paper-full", action="store_true", help="also collect the whole paper recipe per renderer")
    ap.add_argument("--image-size", type=int, default=None, help="override the paper recipe's 416 px")
    ap.add_argument("--no-shadows", action="store_true", help="render without shadows")
    ap.add_argument("--renderers", default="gl,tiny", help="comma-separated backends to measure")
    ap.add_argument("--recipes", default="paper", help="comma-separated embedded recipes (the first is the baseline)")
    args = ap.parse_args()
    renderers = [r.strip() for r in args.renderers.split(",") if r.strip()]
    recipes = [r.strip() for r in args.recipes.split(",") if r.strip()]
    figures = {}
    for name, r in [(n, r) for n in recipes for r in renderers]:
        paper = load_recipe(name).override(**{
            "camera.image_size": args.image_size, "scene.shadows": False if args.no_shadows else None,
            "scene.renderer": r})
        small = paper.override(**{"dataset.num_plants": args.plants, "dataset.num_views": args.views})
        f = {"v1": throughput(small, 1, args.repeats), "v2": throughput(small, 2, args.repeats),
             "ms": breakdown(small)}
        if r == "gl":
            f["cull"] = draw_culled_and_whole(small)
        if args.paper_full:
            out = Path(tempfile.mkdtemp(prefix="berry-paper-"))
            t = time.perf_counter()
            collect(paper, out / "ds", workers=2)
            f["paper_s"], f["how"] = time.perf_counter() - t, "measured"
            shutil.rmtree(out, ignore_errors=True)
        else:
            f["paper_s"], f["how"] = paper.dataset.num_images / f["v2"], f"extrapolated from {small.dataset.num_images} views"
        figures[r if len(recipes) == 1 else f"{name}/{r}"] = (paper, f)
    paper = next(iter(figures.values()))[0]
    print(f"berrydata collect benchmark: {paper.camera.image_size} px, shadows {paper.scene.shadows}, "
          f"{args.plants} plants x {args.views} views per run, renderers {', '.join(renderers)}, "
          f"recipes {', '.join(recipes)}")
    rows = []
    for r, (p, f) in figures.items():
        ms = f["ms"]
        rows += [
            (f"{r}: views/s, 1 worker", f"{f['v1']:.2f}"),
            (f"{r}: views/s, 2 workers", f"{f['v2']:.2f}"),
            (f"{r}: scaling 2 / 1 workers", f"{f['v2'] / f['v1']:.2f}x"),
            (f"{r}: render ms / frame (bare draw, 1 process)", f"{ms['render']:.1f}"),
            *([(f"{r}: draw ms / frame, tiles in reach / every tile (the same image)",
                f"{f['cull'][0]:.1f} / {f['cull'][1]:.1f} ({f['cull'][1] / f['cull'][0]:.2f}x)")] if "cull" in f else []),
            (f"{r}: pipeline ms / view (1 process)", f"{ms['pipeline']:.1f}"),
            (f"{r}: pipeline / render", f"{ms['pipeline'] / ms['render']:.2f}"),
            (f"{r}: of which ms / view: plant build + upload, noise, annotate, JPEG, write, other",
             ", ".join(f"{ms[k]:.1f}" for k in ("set_plant", "noise", "annotate", "encode", "write", "other"))),
            (f"{r}: {p.dataset.name} recipe, {p.dataset.num_images} images, 2 workers",
             f"{f['paper_s'] / 60:.1f} min ({f['how']})"),
        ]
    for name in recipes[1:]:
        for r in renderers:
            a, b = figures[f"{recipes[0]}/{r}"][1], figures[f"{name}/{r}"][1]
            rows += [(f"{name} / {recipes[0]} time per view, {r}, 2 workers", f"{a['v2'] / b['v2']:.2f}x"),
                     (f"{name} / {recipes[0]} time per view, {r}, 1 process (pipeline)",
                      f"{b['ms']['pipeline'] / a['ms']['pipeline']:.2f}x")]
    if "gl" in figures and "tiny" in figures:
        g, t = figures["gl"][1]["ms"]["render"], figures["tiny"][1]["ms"]["render"]
        rows.append(("gl / tiny render time per frame, same scenes", f"{g / t:.3f}"))
    w = max(len(r[0]) for r in rows)
    print(f"| {'figure'.ljust(w)} | value |")
    print(f"|{'-' * (w + 2)}|-------|")
    for name, val in rows:
        print(f"| {name.ljust(w)} | {val} |")


if __name__ == "__main__":
    main()
