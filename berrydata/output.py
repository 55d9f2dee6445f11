"""The output folder of a collection: its part files, resume, shards, and the step that completes it.

Each finished plant leaves a part file (``DIR/parts/plant_XXXXXX.json``: a ``PlantResult``, written
atomically after its images, ``store_plant``); the COCO files and the complete manifest are written
from the part files, in plant order, once every plant is done (``finalize``). So the output does not
depend on the number of workers or the order in which plants finish, a killed collection resumes
where it stopped (``prepare_output``), and shards (``--shard I/N``: plants p with p mod N = I,
``shard_plants``) merge into the dataset a single run writes (``merge``). Collect, resume and merge
all end in ``finalize``, so they write the same bytes.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from . import __version__
from .atomic import atomic_write_bytes, atomic_write_json
from .coco import (FORMAT, MANIFEST, annotation_path, coco_document, coco_info, image_dir, image_size, read_manifest,
                   read_split)
from .errors import DatasetError
from .plant import CATEGORIES
from .recipe import Recipe, recipe_from_dict
from .scene import describe_renderer
from .stats import filter_agreement

__all__ = ["PARTS", "PlantResult", "part_path", "store_plant", "prepare_output", "unfinished_manifest",
           "shard_plants", "parse_shard", "finalize", "merge"]

PARTS = "parts"  # DIR/parts/plant_XXXXXX.json: finished plants of an unfinished collection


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


def part_path(root: str | os.PathLike, plant_id: int) -> Path:
    """Where a finished plant's result waits until the dataset is finalised."""
    return Path(root) / PARTS / f"plant_{plant_id:06d}.json"


def store_plant(out: Path, res: PlantResult, files: dict[str, bytes]) -> None:
    """Write a plant's images, then its part file: a plant counts as finished only once all are on disk."""
    for rel, data in files.items():
        atomic_write_bytes(out / rel, data)
    atomic_write_json(part_path(out, res.plant_id), res.to_json())


def _same(a: dict, b: dict) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _remove_ours(out: Path) -> None:
    """Remove berrydata's own files from ``out`` (nothing else)."""
    for sub in ("images", "annotations", PARTS):
        shutil.rmtree(out / sub, ignore_errors=True)
    (out / MANIFEST).unlink(missing_ok=True)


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


def unfinished_manifest(recipe: Recipe, shard: tuple[int, int] | None, renderer: dict | None) -> dict:
    """The manifest of an unfinished dataset (finalize adds counts and stats, and completes it)."""
    return {"format": FORMAT, "complete": False, "name": recipe.dataset.name, "version": __version__,
            "seed": recipe.dataset.seed, "shard": _shard_json(shard), "recipe": recipe.to_dict(), "renderer": renderer}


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
    counts = {}
    for split, (imgs, anns) in per_split.items():
        atomic_write_json(annotation_path(out, split),
                          coco_document(coco_info(ds.name, ds.seed, split), imgs, anns, CATEGORIES))
        counts[split] = {
            "images": len(imgs),
            "annotations": sum(1 for a in anns if not a["iscrowd"]),
            "ignored": sum(1 for a in anns if a["iscrowd"]),
            "per_category": {c["name"]: sum(1 for a in anns if a["category_id"] == c["id"] and not a["iscrowd"])
                             for c in CATEGORIES},
        }
    all_anns = [a for _, anns in per_split.values() for a in anns]
    manifest = {
        **unfinished_manifest(recipe, shard, renderer),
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
    atomic_write_json(out / MANIFEST, unfinished_manifest(recipe, None, first.get("renderer")), indent=2)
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
