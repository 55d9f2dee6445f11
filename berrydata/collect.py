"""Algorithm 1 end to end: plants -> views -> rendered images -> annotated COCO dataset.

For each of ``num_plants`` plants: generate the plant, then for each of ``num_views`` views sample
a viewpoint uniformly in the workspace J, render, project each berry to a box and keep the boxes of
berries that are not occluded (``annotate``).

Randomness: plant i's model comes from ``SeedSequence([seed, 0, i])`` and view k of plant i (its
pose, lighting and pixel noise) from ``SeedSequence([seed, 1, i, k])``, so any plant or view can be
recomputed alone, in any process, in any order. Plants are split into train/val/test by a
permutation drawn from ``SeedSequence([seed, 2])``.

Rendering runs in worker processes (``workers``), each with its own renderer (``scene.Scene``: a
pybullet client or a GL context), run by ``berrydata.pool``: a process is replaced after
``pool.PLANTS_PER_PROCESS`` plants because pybullet does not give back the memory of removed visual shapes.
The recipe's ``scene.renderer`` is resolved once, before anything is written ("auto": gl where a
headless context can be made, else tiny); every worker renders with that backend, the manifest
records it (``renderer``: backend and, for gl, the driver's vendor, renderer and version strings),
and a collection is only resumed or merged with the same renderer.

Each finished plant leaves a part file (``DIR/parts/plant_XXXXXX.json``, written atomically after its
images); the COCO files are written from the part files, in plant order, once every plant is done.
So the output does not depend on the number of workers or the order in which plants finish, a
killed collection resumes where it stopped, and shards (``--shard I/N``: plants p with p mod N = I)
merge into the dataset a single run writes.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from . import __version__, pool
from .annotate import BerryAnnotation, annotate_view
from .coco import (FORMAT, MANIFEST, annotation_path, atomic_write_bytes, atomic_write_json, coco_document,
                   image_dir, image_name, image_size, read_manifest, read_split)
from .errors import DatasetError
from .plant import CATEGORIES, Plant, generate_plant
from .recipe import Recipe
from .scene import describe_renderer, renderer_info

__all__ = ["plant_rng", "view_rng", "assign_splits", "render_views", "render_plant", "store_plant", "PlantRenderer",
           "PlantResult", "collect",
           "prepare_output", "finalize", "merge", "shard_plants", "parse_shard", "part_path"]

PARTS = "parts"  # DIR/parts/plant_XXXXXX.json: finished plants of an unfinished collection


def plant_rng(seed: int, plant_id: int) -> np.random.Generator:
    """The generator of plant ``plant_id``'s model."""
    return np.random.default_rng(np.random.SeedSequence([seed, 0, plant_id]))


def view_rng(seed: int, plant_id: int, view_id: int) -> np.random.Generator:
    """The generator of one view: its pose, lighting and pixel noise."""
    return np.random.default_rng(np.random.SeedSequence([seed, 1, plant_id, view_id]))


def assign_splits(recipe: Recipe) -> list[str]:
    """Split name of each plant (num_plants,), by a seeded permutation; counts follow the fractions."""
    n = recipe.dataset.num_plants
    order = np.random.default_rng(np.random.SeedSequence([recipe.dataset.seed, 2])).permutation(n)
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


def _xywh(b) -> list[float]:
    return [round(b[0], 3), round(b[1], 3), round(b[2] - b[0], 3), round(b[3] - b[1], 3)]


def annotation_record(a: BerryAnnotation, plant: Plant, recipe: Recipe) -> dict:
    """The COCO annotation of one berry in one view (without ``id`` and ``image_id``)."""
    berry = plant.berries[a.berry_id]
    box = a.bbox_sphere if recipe.annotate.bbox == "sphere" or a.bbox_visible is None else a.bbox_visible
    return {
        "category_id": a.category_id,
        "bbox": _xywh(box),
        "area": float(a.visible_pixels),
        "iscrowd": 0 if a.keep else 1,
        "segmentation": a.segmentation,
        "berry_id": a.berry_id,
        "stage": a.stage,
        "center_world": [round(float(x), 6) for x in berry.center],
        "radius": round(float(berry.radius), 6),
        "visible_fraction": round(a.visible_fraction, 4),
        "hue_fraction": round(a.hue_fraction, 4),
        "bbox_visible": _xywh(a.bbox_visible) if a.bbox_visible else None,
        "bbox_sphere": _xywh(a.bbox_sphere),
    }


@dataclass
class PlantResult:
    """Everything one plant contributes to the dataset (its part file holds exactly this)."""

    plant_id: int
    split: str
    images: list[dict] = field(default_factory=list)  # COCO image entries (with id)
    annotations: list[list[dict]] = field(default_factory=list)  # per image, without id / image_id
    berries: int = 0
    dropped_berries: int = 0

    def to_json(self) -> dict:
        return {"plant_id": self.plant_id, "split": self.split, "images": self.images,
                "annotations": self.annotations, "berries": self.berries, "dropped_berries": self.dropped_berries}

    @staticmethod
    def from_json(d: dict) -> "PlantResult":
        return PlantResult(int(d["plant_id"]), str(d["split"]), list(d["images"]), list(d["annotations"]),
                           int(d["berries"]), int(d["dropped_berries"]))


def render_views(recipe: Recipe, scene, plant_id: int):
    """Algorithm 1 for one plant, without writing: yields (plant, view_id, camera, render, annotations).

    ``scene`` is a ``scene.Scene``; the plant is put into it first. Every view's randomness comes
    from ``view_rng(seed, plant_id, view_id)`` alone.
    """
    ds = recipe.dataset
    plant = generate_plant(recipe.plant, plant_rng(ds.seed, plant_id), plant_id)
    scene.set_plant(plant)
    for view_id in range(ds.num_views):
        rng = view_rng(ds.seed, plant_id, view_id)
        theta, phi = recipe.workspace.sample(rng, 1)[0]
        cam = recipe.camera.at(theta, phi)
        render = scene.render(cam, rng)
        anns = annotate_view(plant, cam, render.rgb, render.berry_mask, scene.berry_meshes, recipe.annotate)
        yield plant, view_id, cam, render, anns


def render_plant(recipe: Recipe, scene, plant_id: int, split: str) -> tuple[PlantResult, dict[str, bytes]]:
    """One plant of Algorithm 1, in memory: its result and its encoded images by path in the dataset."""
    ds = recipe.dataset
    res = PlantResult(plant_id, split)
    files: dict[str, bytes] = {}
    params = [cv2.IMWRITE_JPEG_QUALITY, ds.jpeg_quality] if ds.image_format == "jpg" else []
    for plant, view_id, cam, render, anns in render_views(recipe, scene, plant_id):
        res.berries, res.dropped_berries = len(plant.berries), plant.dropped_berries
        name = image_name(plant_id, view_id, ds.image_format)
        ok, buf = cv2.imencode("." + ds.image_format, render.rgb[..., ::-1], params)
        if not ok:  # pragma: no cover - OpenCV failure
            raise RuntimeError(f"could not encode {name}")
        files[f"images/{split}/{name}"] = buf.tobytes()
        w, h = cam.size
        lt = render.lighting
        res.images.append({
            "id": plant_id * ds.num_views + view_id + 1,
            "file_name": name,
            "width": w,
            "height": h,
            "plant_id": plant_id,
            "view_id": view_id,
            "theta": round(cam.theta, 6),
            "phi": round(cam.phi, 6),
            "camera_K": np.round(cam.K, 6).tolist(),
            "world_to_camera": np.round(cam.world_to_camera, 6).tolist(),
            "lighting": {"direction": [round(x, 4) for x in lt.direction], "color": [round(x, 4) for x in lt.color],
                         "ambient": round(lt.ambient, 4), "diffuse": round(lt.diffuse, 4),
                         "specular": round(lt.specular, 4)},
        })
        kept = [a for a in anns if a.keep or recipe.annotate.rejected == "ignore"]
        res.annotations.append([annotation_record(a, plant, recipe) for a in kept])
    return res, files


def store_plant(out: Path, res: PlantResult, files: dict[str, bytes]) -> None:
    """Write a plant's images, then its part file: a plant counts as finished only once all are on disk."""
    for rel, data in files.items():
        atomic_write_bytes(out / rel, data)
    atomic_write_json(part_path(out, res.plant_id), res.to_json())


class PlantRenderer:
    """Renders whole plants of one recipe into an output folder; one per process (owns a Scene)."""

    def __init__(self, recipe: Recipe, out: str | os.PathLike | None, splits: list[str]):
        from .scene import Scene  # pybullet is imported in the rendering process only

        self.recipe = recipe
        self.out = None if out is None else Path(out)
        self.splits = splits
        self.scene = Scene(recipe.scene, leaflet_size=recipe.plant.leaflet_size)

    def render(self, plant_id: int) -> tuple[PlantResult, dict[str, bytes]]:
        return render_plant(self.recipe, self.scene, plant_id, self.splits[plant_id])

    def __call__(self, plant_id: int) -> PlantResult:
        res, files = self.render(plant_id)
        store_plant(self.out, res, files)
        return res

    def close(self):
        self.scene.close()


# --- worker processes --------------------------------------------------------------------------
def _render_and_store(renderer: PlantRenderer, plant_id: int) -> PlantResult:
    """A pool task (``berrydata.pool``): one plant rendered and stored by the process's renderer."""
    return renderer(plant_id)


def part_path(root: str | os.PathLike, plant_id: int) -> Path:
    """Where a finished plant's result waits until the dataset is finalised."""
    return Path(root) / PARTS / f"plant_{plant_id:06d}.json"


def _same(a: dict, b: dict) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _remove_ours(out: Path) -> None:
    """Remove berrydata's own files from ``out`` (nothing else)."""
    for sub in ("images", "annotations", PARTS):
        shutil.rmtree(out / sub, ignore_errors=True)
    (out / MANIFEST).unlink(missing_ok=True)


# --- Ray ---------------------------------------------------------------------------------------
_RAY_RENDERER: tuple[str, PlantRenderer] | None = None


def _ray_render(recipe_json: str, splits: list[str], plant_id: int):
    """A Ray task: render one plant, return its result and image bytes (no shared filesystem needed)."""
    global _RAY_RENDERER
    from .recipe import recipe_from_dict

    if _RAY_RENDERER is None or _RAY_RENDERER[0] != recipe_json:
        if _RAY_RENDERER is not None:
            _RAY_RENDERER[1].close()
        _RAY_RENDERER = (recipe_json, PlantRenderer(recipe_from_dict(json.loads(recipe_json)), None, splits))
    res, files = _RAY_RENDERER[1].render(plant_id)
    return res.to_json(), files


def _collect_ray(recipe: Recipe, out: Path, todo: list[int], splits: list[str], workers: int,
                 address: str | None, progress, gpus_per_worker: float = 0.0) -> None:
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


def prepare_output(out: str | os.PathLike, recipe: Recipe, shard: tuple[int, int] | None = None,
                   overwrite: bool = False, renderer: dict | None = None) -> set[int]:
    """Check ``out`` before anything is written; returns the plants already finished there.

    * missing or empty: a fresh start;
    * an unfinished collection of the same recipe and shard: resumed (its finished plants are kept);
    * a complete dataset, or an unfinished one of another recipe: an error unless ``overwrite``;
    * anything else is a foreign folder: an error. Only berrydata's own files are ever removed.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DatasetError(f"--out {out} exists and is not a folder")
    if not out.is_dir() or not any(out.iterdir()):
        return set()
    manifest = read_manifest(out)  # raises on a malformed one
    if manifest is None:
        raise DatasetError(f"--out {out} is not empty and is not a berrydata dataset; choose another folder")
    if overwrite:
        _remove_ours(out)
        return set()
    if manifest.get("complete") is True:
        raise DatasetError(f"--out {out} already holds a complete dataset; pass --overwrite to replace it")
    same = _same(manifest.get("recipe", {}), recipe.to_dict()) and manifest.get("shard") == _shard_json(shard)
    if not same:
        raise DatasetError(f"--out {out} holds an unfinished collection of another recipe or shard; "
                           f"pass --overwrite to discard it")
    if renderer is not None and manifest.get("renderer") != renderer:
        raise DatasetError(f"--out {out} holds an unfinished collection rendered by "
                           f"{describe_renderer(manifest.get('renderer'))}, not {describe_renderer(renderer)}; "
                           f"resume it with the same renderer or pass --overwrite")
    # resume: stray temporary files of killed writers go; finished plants stay
    for tmp in out.rglob(".*.tmp"):
        tmp.unlink(missing_ok=True)
    done = set()
    for path in (out / PARTS).glob("plant_*.json") if (out / PARTS).is_dir() else ():
        try:
            res = PlantResult.from_json(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError, KeyError, TypeError):
            continue  # unreadable: the plant is rendered again
        if all((image_dir(out, res.split) / img["file_name"]).is_file() for img in res.images):
            done.add(res.plant_id)
    return done


def _manifest(recipe: Recipe, shard: tuple[int, int] | None, renderer: dict | None) -> dict:
    """The manifest of an unfinished dataset (finalize adds counts and stats, and completes it)."""
    return {"format": FORMAT, "complete": False, "name": recipe.dataset.name, "version": __version__,
            "seed": recipe.dataset.seed, "shard": _shard_json(shard), "recipe": recipe.to_dict(), "renderer": renderer}


def resolve_renderer(recipe: Recipe) -> tuple[Recipe, dict]:
    """The recipe with ``scene.renderer`` resolved ("auto" -> "gl" or "tiny") and the renderer's record.

    Probed in a child process (``scene.renderer_info``); raises ``RendererError`` for "gl" where no
    headless context can be made.
    """
    info = renderer_info(recipe.scene)
    return replace(recipe, scene=replace(recipe.scene, renderer=info["backend"])), info


def _shard_json(shard: tuple[int, int] | None):
    return None if shard is None else {"index": shard[0], "count": shard[1]}


def shard_plants(num_plants: int, shard: tuple[int, int] | None) -> list[int]:
    """The plants of a shard I/N: those p with p mod N = I (all plants without a shard)."""
    if shard is None:
        return list(range(num_plants))
    i, n = shard
    return [p for p in range(num_plants) if p % n == i]


def parse_shard(text: str) -> tuple[int, int]:
    """'I/N' -> (I, N) with 0 <= I < N."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise DatasetError(f"--shard must look like I/N (e.g. 0/4), got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise DatasetError(f"--shard I/N needs 0 <= I < N, got {text!r}")
    return i, n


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
    atomic_write_json(out / MANIFEST, _manifest(recipe, shard, renderer), indent=2)
    splits = assign_splits(recipe)
    plants = shard_plants(ds.num_plants, shard)
    todo = [p for p in plants if p not in done]
    for s in {splits[p] for p in plants}:
        image_dir(out, s).mkdir(parents=True, exist_ok=True)
    (out / PARTS).mkdir(exist_ok=True)
    if todo and backend == "ray":
        _collect_ray(render_recipe, out, todo, splits, workers, ray_address, progress, gpus_per_worker)
    elif todo:
        for res in pool.imap(PlantRenderer, (render_recipe, str(out), splits), _render_and_store, todo, workers,
                             inline=False):
            if progress is not None:
                progress(res)
    results = [PlantResult.from_json(json.loads(part_path(out, p).read_text(encoding="utf-8"))) for p in plants]
    manifest = finalize(out, recipe, results, shard, renderer)
    shutil.rmtree(out / PARTS, ignore_errors=True)
    return manifest


def finalize(out: Path, recipe: Recipe, results: list[PlantResult], shard: tuple[int, int] | None = None,
             renderer: dict | None = None) -> dict:
    """Write the COCO files and the complete manifest from per-plant results (any order).

    Images and annotations follow plant, view and berry order; annotation ids count from 1 in each
    split. Collect, resume and merge all end here, so they write the same bytes.
    """
    ds = recipe.dataset
    results = sorted(results, key=lambda r: r.plant_id)
    per_split: dict[str, tuple[list, list]] = {s: ([], []) for s, _ in ds.splits}
    stats = {"berries": 0, "dropped_berries": 0}
    for res in results:
        imgs, anns = per_split[res.split]
        for img, img_anns in zip(res.images, res.annotations):
            imgs.append(img)
            for a in img_anns:
                anns.append({"id": len(anns) + 1, "image_id": img["id"], **a})
        stats["berries"] += res.berries
        stats["dropped_berries"] += res.dropped_berries
    info = {"description": f"berrydata {ds.name}", "version": __version__, "year": 2026,
            "contributor": "berrydata (procedural, pybullet)", "seed": ds.seed}
    counts = {}
    for split, (imgs, anns) in per_split.items():
        atomic_write_json(annotation_path(out, split), coco_document({**info, "split": split}, imgs, anns, CATEGORIES))
        counts[split] = {
            "images": len(imgs),
            "annotations": sum(1 for a in anns if not a["iscrowd"]),
            "ignored": sum(1 for a in anns if a["iscrowd"]),
            "per_category": {c["name"]: sum(1 for a in anns if a["category_id"] == c["id"] and not a["iscrowd"])
                             for c in CATEGORIES},
        }
    all_anns = [a for _, anns in per_split.values() for a in anns]
    manifest = {
        **_manifest(recipe, shard, renderer),
        "complete": True,
        "plants": [[r.plant_id, r.berries, r.dropped_berries] for r in results],  # plant id, berries, dropped
        "counts": counts,
        "num_images": sum(c["images"] for c in counts.values()),
        "stats": {**stats, **filter_agreement(all_anns, recipe)},
    }
    atomic_write_json(out / MANIFEST, manifest, indent=2)
    return manifest


def merge(out: str | os.PathLike, shard_dirs: list[str | os.PathLike], overwrite: bool = False) -> dict:
    """Combine complete shards of one recipe into the dataset a single run would have written.

    The shards must share recipe and shard count, and hold every index 0..N-1 exactly once.
    Image files are copied; annotation ids are renumbered as a single run numbers them.
    """
    from .recipe import recipe_from_dict

    if not shard_dirs:
        raise DatasetError("merge needs at least one shard folder")
    manifests = []
    for d in shard_dirs:
        m = read_manifest(d)
        if m is None:
            raise DatasetError(f"{d} is not a berrydata dataset (no dataset.json)")
        if m.get("complete") is not True:
            raise DatasetError(f"shard {d} is not complete; finish it first (run its collect command again)")
        if not isinstance(m.get("shard"), dict):
            raise DatasetError(f"{d} is not a shard (it was collected without --shard)")
        try:
            m["shard"] = {"index": int(m["shard"]["index"]), "count": int(m["shard"]["count"])}
            m["plants"] = [(int(p), int(b), int(x)) for p, b, x in m["plants"]]
            if not isinstance(m["recipe"], dict):
                raise TypeError
        except (KeyError, TypeError, ValueError):
            raise DatasetError(f"shard {d}: its manifest lacks a valid shard, plants or recipe entry") from None
        manifests.append(m)
    first = manifests[0]
    count = first["shard"]["count"]
    for d, m in zip(shard_dirs, manifests):
        if not _same(m["recipe"], first["recipe"]):
            raise DatasetError(f"shard {d} was collected from another recipe or seed than {shard_dirs[0]}")
        if m["shard"]["count"] != count:
            raise DatasetError(f"shard {d} is one of {m['shard']['count']}, not of {count}")
        if m.get("renderer") != first.get("renderer"):
            raise DatasetError(f"shard {d} was rendered by {describe_renderer(m.get('renderer'))}, {shard_dirs[0]} by "
                               f"{describe_renderer(first.get('renderer'))}: shards of one dataset need one renderer")
    indices = [m["shard"]["index"] for m in manifests]
    dup = sorted({i for i in indices if indices.count(i) > 1})
    if dup:
        raise DatasetError(f"shard {'/'.join(map(str, dup))}/{count} given more than once")
    missing = sorted(set(range(count)) - set(indices))
    if missing:
        raise DatasetError(f"missing shard(s) {', '.join(f'{i}/{count}' for i in missing)}")
    recipe = recipe_from_dict(first["recipe"])
    out = Path(out)
    prepare_output(out, recipe, None, overwrite)
    if out.is_dir() and any(out.iterdir()):
        raise DatasetError(f"--out {out} holds an unfinished collection; pass --overwrite to replace it")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / MANIFEST, _manifest(recipe, None, first.get("renderer")), indent=2)
    results: dict[int, PlantResult] = {}
    for d, m in zip(shard_dirs, manifests):
        d = Path(d)
        for pid, berries, dropped in m["plants"]:
            results[pid] = PlantResult(pid, "", berries=berries, dropped_berries=dropped)
        for split, _ in recipe.dataset.splits:
            doc = read_split(d, split)  # schema, ids, safe file names
            by_image: dict[int, list[dict]] = {}
            for a in doc["annotations"]:
                by_image.setdefault(a["image_id"], []).append({k: v for k, v in a.items() if k not in ("id", "image_id")})
            for img in doc["images"]:
                res = results.get(img.get("plant_id"))
                if res is None:
                    raise DatasetError(f"shard {d}: image {img['id']} belongs to plant {img.get('plant_id')!r}, "
                                       f"which its manifest does not list")
                src = image_dir(d, split) / img["file_name"]
                if image_size(src) != (img["width"], img["height"]):
                    raise DatasetError(f"shard {d}: image {img['file_name']} is missing, unreadable or not "
                                       f"{img['width']}x{img['height']} as its annotations say")
                res.split = split
                res.images.append(img)
                res.annotations.append(by_image.get(img["id"], []))
                atomic_write_bytes(image_dir(out, split) / img["file_name"], src.read_bytes())
    for r in results.values():
        order = sorted(range(len(r.images)), key=lambda k: r.images[k]["view_id"])
        r.images = [r.images[k] for k in order]
        r.annotations = [r.annotations[k] for k in order]
    return finalize(out, recipe, list(results.values()), renderer=first.get("renderer"))


def filter_agreement(annotations: list[dict], recipe: Recipe) -> dict:
    """How the hue heuristic's keep/reject decisions agree with exact visibility's, on every in-frame berry.

    Exact visibility at ``min_visible`` is the reference: precision = of the berries the hue filter keeps,
    the share exact visibility keeps too; recall = of the berries exact visibility keeps, the share the
    hue filter keeps. Only meaningful with ``rejected = "ignore"`` (dropped berries are not recorded).
    """
    a = recipe.annotate
    vis = np.array([x["visible_fraction"] >= a.min_visible for x in annotations], bool)
    hue = np.array([x["hue_fraction"] >= a.min_hue for x in annotations], bool)
    tp = int((vis & hue).sum())
    return {
        "in_frame_berries": len(annotations),
        "hue_vs_visible": {
            "min_visible": a.min_visible,
            "min_hue": a.min_hue,
            "precision": round(tp / max(1, int(hue.sum())), 4),
            "recall": round(tp / max(1, int(vis.sum())), 4),
            "agreement": round(float((vis == hue).mean()) if len(vis) else 1.0, 4),
        },
    }
