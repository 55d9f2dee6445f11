"""Algorithm 1 end to end: plants -> views -> rendered images -> annotated COCO dataset.

For each of ``num_plants`` plants: generate the plant, then for each of ``num_views`` views sample
a viewpoint uniformly in the workspace J, render, project each berry to a box and keep the boxes of
berries that are not occluded (``annotate``). This module runs a collection (``collect``); its
parts have a home each:

* ``berrydata.seeds``: the seeding scheme (plant i from ``plant_rng(seed, i)``, view k of plant i
  from ``view_rng(seed, i, k)``, the train/val/test permutation from ``split_rng(seed)``), so any
  plant or view can be recomputed alone, in any process, in any order;
* ``berrydata.render``: one plant rendered, annotated and encoded (``render_plant``, ``PlantRenderer``);
* ``berrydata.output``: the output folder -- part files, resume, shards, ``finalize`` and ``merge``;
* ``berrydata.pool``: the local worker processes; ``berrydata.collect_ray``: the Ray backend.

Rendering runs in worker processes (``workers``), each with its own renderer (``scene.Scene``: a
pybullet client or a GL context), run by ``berrydata.pool``: a process is replaced after
``pool.PLANTS_PER_PROCESS`` plants because pybullet does not give back the memory of removed visual shapes.
The recipe's ``scene.renderer`` is resolved once, before anything is written ("auto": gl where a
headless context can be made, else tiny); every worker renders with that backend, the manifest
records it (``renderer``: backend and, for gl, the driver's vendor, renderer and version strings),
and a collection is only resumed or merged with the same renderer.

Each finished plant leaves a part file, written atomically after its images; the COCO files are
written from the part files, in plant order, once every plant is done. So the output does not depend
on the number of workers or the order in which plants finish, a killed collection resumes where it
stopped, and shards (``--shard I/N``) merge into the dataset a single run writes (``berrydata.output``).

The public names of ``render`` and ``output`` stay importable from here, where users import them
(``from berrydata.collect import collect, merge, PlantRenderer``).
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Callable

from . import pool
from .atomic import atomic_write_json
from .coco import MANIFEST, image_dir
from .collect_ray import collect_ray
from .errors import DatasetError
from .output import (PARTS, PlantResult, finalize, merge, parse_shard, part_path, prepare_output, shard_plants,
                     store_plant, unfinished_manifest)
from .recipe import Recipe
from .render import PlantRenderer, render_plant, render_views
from .scene import renderer_info
from .seeds import split_rng

__all__ = ["assign_splits", "resolve_renderer", "collect",
           # re-exported, public where users import them (their homes: render, output)
           "render_views", "render_plant", "PlantRenderer", "PlantResult", "store_plant", "prepare_output",
           "finalize", "merge", "shard_plants", "parse_shard", "part_path", "PARTS"]


def assign_splits(recipe: Recipe) -> list[str]:
    """Split name of each plant (num_plants,), by a seeded permutation; counts follow the fractions."""
    n = recipe.dataset.num_plants
    order = split_rng(recipe.dataset.seed).permutation(n)
    out = [""] * n
    cum = 0.0
    start = 0
    for k, (name, frac) in enumerate(recipe.dataset.splits):
        cum += frac
        end = n if k == len(recipe.dataset.splits) - 1 else int(round(cum * n))
        for p in order[start:end]:
            out[int(p)] = name
        start = end
    return out


def resolve_renderer(recipe: Recipe) -> tuple[Recipe, dict]:
    """The recipe with ``scene.renderer`` resolved ("auto" -> "gl" or "tiny") and the renderer's record.

    Probed in a child process (``scene.renderer_info``); raises ``RendererError`` for "gl" where no
    headless context can be made.
    """
    info = renderer_info(recipe.scene)
    return replace(recipe, scene=replace(recipe.scene, renderer=info["backend"])), info


def _render_and_store(renderer: PlantRenderer, plant_id: int) -> PlantResult:
    """A pool task (``berrydata.pool``): one plant rendered and stored by the process's renderer."""
    return renderer(plant_id)


def collect(recipe: Recipe, out: str | os.PathLike, workers: int = 1, overwrite: bool = False,
            shard: tuple[int, int] | None = None, progress: Callable[[PlantResult], None] | None = None,
            backend: str = "process", ray_address: str | None = None, gpus_per_worker: float = 0.0,
            on_renderer: Callable[[dict], None] | None = None) -> dict:
    """Collect the dataset of ``recipe`` (or one shard of it) into ``out``; returns the manifest written.

    ``backend``: "process" (``workers`` local processes) or "ray" (one task per plant on the Ray
    cluster at ``ray_address`` or $RAY_ADDRESS, else on a local instance of ``workers`` CPUs; tasks
    send their images back, so no shared filesystem is needed). An interrupted collection started
    again with the same arguments continues where it stopped and ends with the same dataset.
    ``progress`` is called once per plant rendered now. ``gpus_per_worker`` (Ray only) asks Ray for
    that many GPUs per task, so that each gl worker renders on a GPU of its own (Ray sets the task's
    CUDA_VISIBLE_DEVICES; with ``scene.gl_device = 0`` its EGL device is that GPU's). ``on_renderer``
    is called with the renderer's record once it is resolved.
    """
    if workers < 1:
        raise DatasetError(f"--workers must be >= 1, got {workers}")
    if backend not in ("process", "ray"):
        raise DatasetError(f"--backend must be 'process' or 'ray', got {backend!r}")
    render_recipe, renderer = resolve_renderer(recipe)
    done = prepare_output(out, recipe, shard, overwrite, renderer)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if on_renderer is not None:
        on_renderer(renderer)
    ds = recipe.dataset
    atomic_write_json(out / MANIFEST, unfinished_manifest(recipe, shard, renderer), indent=2)
    splits = assign_splits(recipe)
    plants = shard_plants(ds.num_plants, shard)
    todo = [p for p in plants if p not in done]
    for s in {splits[p] for p in plants}:
        image_dir(out, s).mkdir(parents=True, exist_ok=True)
    (out / PARTS).mkdir(exist_ok=True)
    if todo and backend == "ray":
        collect_ray(render_recipe, out, todo, splits, workers, ray_address, progress, gpus_per_worker)
    elif todo:
        for res in pool.imap(PlantRenderer, (render_recipe, str(out), splits), _render_and_store, todo, workers,
                             inline=False):
            if progress is not None:
                progress(res)
    results = [PlantResult.from_json(json.loads(part_path(out, p).read_text(encoding="utf-8"))) for p in plants]
    manifest = finalize(out, recipe, results, shard, renderer)
    shutil.rmtree(out / PARTS, ignore_errors=True)
    return manifest
