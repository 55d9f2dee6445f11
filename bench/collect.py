"""Benchmark of `berrydata collect` (not a test): throughput, worker scaling, render floor, paper recipe.

    python bench/collect.py                 # ~2 minutes on 2 cores
    python bench/collect.py --paper-full    # also collects the whole paper recipe (7000 images)

Prints one table of figures measured in this run:
* views/s with 1 and 2 workers and their ratio (target >= 1.8 on 2 cores);
* the pipeline's time per view over bare getCameraImage time for the same scenes, same size
  (the render floor; target <= 1.15), measured in one process by timing pybullet's call inside it;
* the paper recipe's wall time at 2 workers (target <= 5 min): extrapolated from the measured
  throughput of the paper recipe's settings, or measured whole with --paper-full.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from berrydata.collect import PlantRenderer, assign_splits, collect  # noqa: E402
from berrydata.recipe import load_recipe  # noqa: E402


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


def render_floor(recipe) -> tuple[float, float]:
    """(pipeline ms per view, getCameraImage ms per view) for the same scenes, in one process."""
    from berrydata import scene as scene_mod

    calls = []
    real = scene_mod.pb.getCameraImage

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return real(*a, **k)
        finally:
            calls.append(time.perf_counter() - t)

    out = Path(tempfile.mkdtemp(prefix="berry-floor-"))
    try:
        for s in ("train", "val", "test"):
            (out / "images" / s).mkdir(parents=True)
        (out / "parts").mkdir()
        pr = PlantRenderer(recipe, out, assign_splits(recipe))
        pr(0)  # warm-up: textures, caches
        scene_mod.pb.getCameraImage = timed
        calls.clear()
        t = time.perf_counter()
        for p in range(1, recipe.dataset.num_plants):
            pr(p)
        total = time.perf_counter() - t
        pr.close()
    finally:
        scene_mod.pb.getCameraImage = real
        shutil.rmtree(out, ignore_errors=True)
    n = len(calls)
    return 1000 * total / n, 1000 * sum(calls) / n


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=6, help="plants per throughput run")
    ap.add_argument("--views", type=int, default=20, help="views per plant (the paper recipe's 20)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per worker count (median)")
    ap.add_argument("--paper-full", action="store_true", help="also collect the whole paper recipe")
    ap.add_argument("--image-size", type=int, default=None, help="override the paper recipe's 416 px")
    ap.add_argument("--no-shadows", action="store_true", help="render without shadows")
    args = ap.parse_args()
    paper = load_recipe(ROOT / "datasets" / "paper.toml").override(**{
        "camera.image_size": args.image_size, "scene.shadows": False if args.no_shadows else None})
    small = paper.override(**{"dataset.num_plants": args.plants, "dataset.num_views": args.views})
    v1 = throughput(small, 1, args.repeats)
    v2 = throughput(small, 2, args.repeats)
    pipe, floor = render_floor(small)
    if args.paper_full:
        out = Path(tempfile.mkdtemp(prefix="berry-paper-"))
        t = time.perf_counter()
        collect(paper, out / "ds", workers=2)
        paper_s, how = time.perf_counter() - t, "measured"
        shutil.rmtree(out, ignore_errors=True)
    else:
        paper_s, how = paper.dataset.num_images / v2, f"extrapolated from {small.dataset.num_images} views"
    rows = [
        ("views/s, 1 worker", f"{v1:.2f}", ""),
        ("views/s, 2 workers", f"{v2:.2f}", ""),
        ("scaling 2 / 1 workers", f"{v2 / v1:.2f}x", ">= 1.8x"),
        ("pipeline ms / view (1 process)", f"{pipe:.1f}", ""),
        ("getCameraImage ms / view, same scenes", f"{floor:.1f}", ""),
        ("pipeline / render floor", f"{pipe / floor:.3f}", "<= 1.15"),
        (f"paper recipe, {paper.dataset.num_images} images, 2 workers", f"{paper_s / 60:.1f} min ({how})", "<= 5 min"),
    ]
    print(f"berrydata collect benchmark: {paper.camera.image_size} px, shadows {paper.scene.shadows}, "
          f"{args.plants} plants x {args.views} views per run")
    w = max(len(r[0]) for r in rows)
    print(f"| {'figure'.ljust(w)} | value | target |")
    print(f"|{'-' * (w + 2)}|-------|--------|")
    for name, val, target in rows:
        print(f"| {name.ljust(w)} | {val} | {target} |")


if __name__ == "__main__":
    main()
