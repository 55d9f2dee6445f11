"""Algorithm 1 end to end: plants -> views -> rendered images -> annotated COCO dataset.

For each of ``num_plants`` plants: generate the plant, then for each of ``num_views`` views sample
a viewpoint uniformly in the workspace J, render, project each berry to a box and keep the boxes of
berries that are not occluded (``annotate``).

Randomness: plant i's model comes from ``SeedSequence([seed, 0, i])`` and view k of plant i (its
pose, lighting and pixel noise) from ``SeedSequence([seed, 1, i, k])``, so any plant or view can be
recomputed alone, in any process, in any order. Plants are split into train/val/test by a
permutation drawn from ``SeedSequence([seed, 2])``.

Rendering runs in worker processes (``workers``), each with its own pybullet client; a process is
replaced after ``PLANTS_PER_PROCESS`` plants because pybullet does not give back the memory of
removed visual shapes (measured: ~9 MB per plant). Results come back in plant order, so the output
does not depend on the number of workers.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from . import __version__
from .annotate import BerryAnnotation, annotate_view
from .coco import (FORMAT, MANIFEST, annotation_path, atomic_write_bytes, atomic_write_json, coco_document,
                   image_dir, image_name, read_manifest)
from .errors import DatasetError
from .plant import CATEGORIES, Plant, generate_plant
from .recipe import SPLITS, Recipe

__all__ = ["plant_rng", "view_rng", "assign_splits", "render_views", "PlantRenderer", "PlantResult", "collect", "prepare_output"]

PLANTS_PER_PROCESS = 25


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
    plant_id: int
    split: str
    images: list[dict] = field(default_factory=list)  # COCO image entries (with id)
    annotations: list[list[dict]] = field(default_factory=list)  # per image, without id / image_id
    berries: int = 0
    dropped_berries: int = 0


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


class PlantRenderer:
    """Renders whole plants of one recipe into an output folder; one per process (owns a Scene)."""

    def __init__(self, recipe: Recipe, out: str | os.PathLike, splits: list[str]):
        from .scene import Scene  # pybullet is imported in the rendering process only

        self.recipe = recipe
        self.out = Path(out)
        self.splits = splits
        self.scene = Scene(recipe.scene, leaflet_size=recipe.plant.leaflet_size)

    def __call__(self, plant_id: int) -> PlantResult:
        r = self.recipe
        ds = r.dataset
        split = self.splits[plant_id]
        res = PlantResult(plant_id, split)
        folder = image_dir(self.out, split)
        for plant, view_id, cam, render, anns in render_views(r, self.scene, plant_id):
            res.berries, res.dropped_berries = len(plant.berries), plant.dropped_berries
            name = image_name(plant_id, view_id, ds.image_format)
            bgr = render.rgb[..., ::-1]
            params = [cv2.IMWRITE_JPEG_QUALITY, ds.jpeg_quality] if ds.image_format == "jpg" else []
            ok, buf = cv2.imencode("." + ds.image_format, bgr, params)
            if not ok:  # pragma: no cover - OpenCV failure
                raise RuntimeError(f"could not encode {name}")
            atomic_write_bytes(folder / name, buf.tobytes())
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
            kept = [a for a in anns if a.keep or r.annotate.rejected == "ignore"]
            res.annotations.append([annotation_record(a, plant, r) for a in kept])
        return res

    def close(self):
        self.scene.close()


# --- worker processes --------------------------------------------------------------------------
_WORKER: PlantRenderer | None = None


def _worker_init(recipe: Recipe, out: str, splits: list[str]):
    global _WORKER
    _WORKER = PlantRenderer(recipe, out, splits)


def _worker_run(plant_id: int) -> PlantResult:
    assert _WORKER is not None
    return _WORKER(plant_id)


def prepare_output(out: str | os.PathLike, overwrite: bool = False) -> Path:
    """Check that ``out`` may receive a dataset, before anything is written.

    A missing or empty folder is fine; so is an unfinished berrydata dataset (its partial files are
    replaced). A complete dataset needs ``overwrite``; anything else is a foreign folder and an error.
    Only berrydata's own files are ever removed.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DatasetError(f"--out {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        manifest = read_manifest(out)  # raises on a malformed one
        if manifest is None:
            raise DatasetError(f"--out {out} is not empty and is not a berrydata dataset; choose another folder")
        if manifest.get("complete") is True and not overwrite:
            raise DatasetError(f"--out {out} already holds a complete dataset; pass --overwrite to replace it")
        for sub in ("images", "annotations"):
            shutil.rmtree(out / sub, ignore_errors=True)
        (out / MANIFEST).unlink(missing_ok=True)
    return out


def collect(recipe: Recipe, out: str | os.PathLike, workers: int = 1, overwrite: bool = False,
            progress: Callable[[PlantResult], None] | None = None) -> dict:
    """Collect the dataset of ``recipe`` into ``out``; returns the manifest written.

    ``progress`` is called once per finished plant, in plant order.
    """
    if workers < 1:
        raise DatasetError(f"--workers must be >= 1, got {workers}")
    out = prepare_output(out, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    ds = recipe.dataset
    manifest = {
        "format": FORMAT,
        "complete": False,
        "name": ds.name,
        "version": __version__,
        "seed": ds.seed,
        "recipe": recipe.to_dict(),
    }
    atomic_write_json(out / MANIFEST, manifest, indent=2)
    splits = assign_splits(recipe)
    for s in SPLITS:
        if s in splits:
            image_dir(out, s).mkdir(parents=True, exist_ok=True)
    per_split: dict[str, tuple[list, list]] = {s: ([], []) for s, _ in ds.splits}
    stats = {"berries": 0, "dropped_berries": 0}
    workers = min(workers, ds.num_plants)
    ctx = mp.get_context("fork")
    with ctx.Pool(workers, initializer=_worker_init, initargs=(recipe, str(out), splits),
                  maxtasksperchild=PLANTS_PER_PROCESS) as pool:
        for res in pool.imap(_worker_run, range(ds.num_plants), chunksize=1):
            imgs, anns = per_split[res.split]
            for img, img_anns in zip(res.images, res.annotations):
                imgs.append(img)
                for a in img_anns:
                    anns.append({"id": 0, "image_id": img["id"], **a})
            stats["berries"] += res.berries
            stats["dropped_berries"] += res.dropped_berries
            if progress is not None:
                progress(res)
    counts = {}
    info = {"description": f"berrydata {ds.name}", "version": __version__, "year": 2026,
            "contributor": "berrydata (procedural, pybullet)", "seed": ds.seed}
    for split, (imgs, anns) in per_split.items():
        for k, a in enumerate(anns, start=1):
            a["id"] = k
        atomic_write_json(annotation_path(out, split), coco_document({**info, "split": split}, imgs, anns, CATEGORIES))
        counts[split] = {
            "images": len(imgs),
            "annotations": sum(1 for a in anns if not a["iscrowd"]),
            "ignored": sum(1 for a in anns if a["iscrowd"]),
            "per_category": {c["name"]: sum(1 for a in anns if a["category_id"] == c["id"] and not a["iscrowd"])
                             for c in CATEGORIES},
        }
    all_anns = [a for _, anns in per_split.values() for a in anns]
    manifest.update({
        "complete": True,
        "counts": counts,
        "num_images": sum(c["images"] for c in counts.values()),
        "stats": {**stats, **filter_agreement(all_anns, recipe)},
    })
    atomic_write_json(out / MANIFEST, manifest, indent=2)
    return manifest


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
