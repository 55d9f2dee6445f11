"""The Ray backend of ``collect`` (``--backend ray``): one Ray task per plant.

Each task renders its plant in a Ray worker process (one ``render.PlantRenderer`` per process, kept
between tasks of the same recipe) and sends back the plant's result and image bytes, which the
caller stores (``output.store_plant``): no shared filesystem is needed. A worker process is replaced
after ``pool.PLANTS_PER_PROCESS`` tasks, as the local pool does, because pybullet does not give back
the memory of removed visual shapes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from . import pool
from .errors import DatasetError
from .output import PlantResult, store_plant
from .recipe import Recipe, recipe_from_dict
from .render import PlantRenderer

__all__ = ["collect_ray"]

_RAY_RENDERER: tuple[str, PlantRenderer] | None = None


def _ray_render(recipe_json: str, splits: list[str], plant_id: int):
    """A Ray task: render one plant, return its result and image bytes (no shared filesystem needed)."""
    global _RAY_RENDERER
    if _RAY_RENDERER is None or _RAY_RENDERER[0] != recipe_json:
        if _RAY_RENDERER is not None:
            _RAY_RENDERER[1].close()
        _RAY_RENDERER = (recipe_json, PlantRenderer(recipe_from_dict(json.loads(recipe_json)), None, splits))
    res, files = _RAY_RENDERER[1].render(plant_id)
    return res.to_json(), files


def collect_ray(recipe: Recipe, out: Path, todo: list[int], splits: list[str], workers: int,
                address: str | None, progress, gpus_per_worker: float = 0.0) -> None:
    """Render and store the plants ``todo`` of ``recipe`` (renderer already resolved) into ``out``.

    On the Ray cluster at ``address`` or $RAY_ADDRESS, else on a local instance of ``workers`` CPUs
    (started and shut down here). ``progress`` is called with each plant's result once it is stored.
    """
    try:
        import ray
    except ImportError:
        raise DatasetError("--backend ray needs Ray: pip install -e '.[ray]'") from None
    started = False
    if not ray.is_initialized():
        if address or os.environ.get("RAY_ADDRESS"):
            ray.init(address=address, log_to_driver=False)  # a running cluster
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)  # a local instance
        started = True
    try:
        # one task per plant; a worker process is replaced after pool.PLANTS_PER_PROCESS plants (pybullet leaks)
        task = ray.remote(num_cpus=1, num_gpus=gpus_per_worker, max_calls=pool.PLANTS_PER_PROCESS)(_ray_render)
        recipe_json = json.dumps(recipe.to_dict(), sort_keys=True)
        pending = [task.remote(recipe_json, splits, p) for p in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            res_json, files = ray.get(ready[0])
            res = PlantResult.from_json(res_json)
            store_plant(out, res, files)
            if progress is not None:
                progress(res)
    finally:
        if started:
            ray.shutdown()
