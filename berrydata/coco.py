"""COCO output: the contract between berrydata and every COCO tool (pycocotools, torchvision, berrydet).

Layout of a dataset folder::

    DIR/dataset.json                          manifest: recipe, seed, version, counts, "complete"
    DIR/annotations/instances_{split}.json    one COCO file per split (train, val, test)
    DIR/images/{split}/p{plant:06d}_v{view:03d}.{jpg|png}

Every file is written atomically (``berrydata.atomic``: a temporary file in the same folder, then ``os.replace``), and
the manifest is written first with ``"complete": false`` and last with ``"complete": true``: a folder
whose manifest is not complete is never taken for a finished dataset.

The schema lives here: ``image_record``, ``annotation_record``, ``coco_info`` and ``coco_document``
build what the COCO files hold (``render`` and ``output`` call them); ``read_split``,
``split_problems`` and ``check_dataset`` read and check them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import __version__
from .atomic import atomic_write_bytes, atomic_write_json  # noqa: F401 - re-exported
from .errors import DatasetError

if TYPE_CHECKING:
    from .annotate import BerryAnnotation
    from .camera import Camera
    from .plant import Berry
    from .scene import Lighting

__all__ = [
    "MANIFEST",
    "FORMAT",
    "atomic_write_bytes",
    "atomic_write_json",
    "read_manifest",
    "is_dataset",
    "annotation_path",
    "image_dir",
    "image_name",
    "image_record",
    "annotation_record",
    "coco_info",
    "coco_document",
]

MANIFEST = "dataset.json"
FORMAT = "berry-coco-1"  # the manifest's "format": bumped when the layout changes


def annotation_path(root: str | os.PathLike, split: str) -> Path:
    return Path(root) / "annotations" / f"instances_{split}.json"


def image_dir(root: str | os.PathLike, split: str) -> Path:
    return Path(root) / "images" / split


def image_name(plant_id: int, view_id: int, ext: str) -> str:
    return f"p{plant_id:06d}_v{view_id:03d}.{ext}"


def read_manifest(root: str | os.PathLike) -> dict | None:
    """The manifest of a dataset folder, or None when the folder has none. Malformed -> DatasetError."""
    path = Path(root) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(f"{path} is not a readable JSON manifest: {e}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise DatasetError(f"{path} is not a berrydata manifest (format {FORMAT!r})")
    return data


def is_dataset(root: str | os.PathLike) -> bool:
    """True when ``root`` holds a complete berrydata dataset."""
    try:
        m = read_manifest(root)
    except DatasetError:
        return False
    return bool(m and m.get("complete") is True)


def image_record(plant_id: int, view_id: int, num_views: int, file_name: str, camera: Camera,
                 lighting: Lighting) -> dict:
    """The COCO image entry of view ``view_id`` of plant ``plant_id``, with berrydata's extra fields.

    Its id is ``plant_id * num_views + view_id + 1``: unique in the dataset, whatever the split.
    """
    w, h = camera.size
    lt = lighting
    return {
        "id": plant_id * num_views + view_id + 1,
        "file_name": file_name,
        "width": w,
        "height": h,
        "plant_id": plant_id,
        "view_id": view_id,
        "theta": round(camera.theta, 6),
        "phi": round(camera.phi, 6),
        "camera_K": np.round(camera.K, 6).tolist(),
        "world_to_camera": np.round(camera.world_to_camera, 6).tolist(),
        "lighting": {"direction": [round(x, 4) for x in lt.direction], "color": [round(x, 4) for x in lt.color],
                     "ambient": round(lt.ambient, 4), "diffuse": round(lt.diffuse, 4),
                     "specular": round(lt.specular, 4), **({"cloud": round(lt.cloud, 4)} if lt.cloud else {})},
    }


def _xywh(b) -> list[float]:
    return [round(b[0], 3), round(b[1], 3), round(b[2] - b[0], 3), round(b[3] - b[1], 3)]


def annotation_record(a: BerryAnnotation, berry: Berry, bbox: str = "sphere") -> dict:
    """The COCO annotation of one berry in one view (without ``id`` and ``image_id``, which ``finalize`` numbers).

    ``berry`` is the plant's berry ``a.berry_id``; ``bbox`` is the recipe's ``annotate.bbox``: "sphere"
    (the bounding sphere's box), "visible" (the tight box of the visible pixels, where there are any)
    or "amodal" (the tight box of the whole berry's silhouette in the image, its occluded parts too, as
    photographs' labellers box a berry half behind a leaf; where it has one). Otherwise the sphere box.
    """
    box = {"visible": a.bbox_visible, "amodal": a.bbox_amodal}.get(bbox) or a.bbox_sphere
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
        **({"ripeness": berry.ripeness} if berry.ripeness is not None else {}),
    }


def coco_info(name: str, seed: int, split: str) -> dict:
    """The ``info`` entry of a split's COCO file."""
    return {"description": f"berrydata {name}", "version": __version__, "year": 2026,
            "contributor": "berrydata (procedural, pybullet)", "seed": seed, "split": split}


def coco_document(info: dict, images: list[dict], annotations: list[dict], categories) -> dict:
    """A COCO detection document (with RLE segmentations)."""
    return {
        "info": info,
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": [dict(c) for c in categories],
    }


# ---------------------------------------------------------------------------------------------
# reading: every problem of foreign or hostile input is a DatasetError naming it
# ---------------------------------------------------------------------------------------------
def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    import math

    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def safe_relative(name) -> bool:
    """True when ``name`` is a relative path that stays inside its folder (no '..', no absolute, no NUL)."""
    from pathlib import PurePosixPath, PureWindowsPath

    if not isinstance(name, str) or not name or "\x00" in name or "\\" in name:
        return False
    p = PurePosixPath(name)
    if p.is_absolute() or PureWindowsPath(name).is_absolute() or PureWindowsPath(name).drive:
        return False
    return all(part not in ("..", "") for part in p.parts) and name not in (".",)


def _entries(items: list, what: str, where: str, problems: list[str]):
    """Yield (id, entry) of the objects of a COCO list that have an integer id; report the others
    and repeated ids into ``problems``."""
    seen = set()
    for k, item in enumerate(items):
        if not isinstance(item, dict):
            problems.append(f"{where}: {what}s[{k}] is not an object")
            continue
        iid = item.get("id")
        if not _is_int(iid):
            problems.append(f"{where}: {what}s[{k}] has no integer 'id'")
            continue
        if iid in seen:
            problems.append(f"{where}: {what} id {iid} is not unique")
        seen.add(iid)
        yield iid, item


def split_problems(doc, split: str) -> list[str]:
    """Schema problems of one COCO detection document (empty list: well formed)."""
    where = f"instances_{split}.json"
    if not isinstance(doc, dict):
        return [f"{where}: not a JSON object"]
    problems = []
    for key in ("images", "annotations", "categories"):
        if not isinstance(doc.get(key), list):
            problems.append(f"{where}: '{key}' is missing or not a list")
    if problems:
        return problems
    cat_ids = set()
    for k, c in enumerate(doc["categories"]):
        if not isinstance(c, dict) or not _is_int(c.get("id")) or not isinstance(c.get("name"), str):
            problems.append(f"{where}: categories[{k}] needs an integer 'id' and a string 'name'")
            continue
        if c["id"] in cat_ids:
            problems.append(f"{where}: category id {c['id']} is not unique")
        cat_ids.add(c["id"])
    images = {}
    for iid, img in _entries(doc["images"], "image", where, problems):
        name = img.get("file_name")
        if not isinstance(name, str):
            problems.append(f"{where}: image {iid} has no string 'file_name'")
        elif not safe_relative(name):
            problems.append(f"{where}: image {iid} file_name {name!r} escapes the dataset folder")
        w, h = img.get("width"), img.get("height")
        if not (_is_int(w) and _is_int(h) and w > 0 and h > 0):
            problems.append(f"{where}: image {iid} needs positive integer 'width' and 'height'")
            w = h = None
        images[iid] = (w, h)
    for aid, a in _entries(doc["annotations"], "annotation", where, problems):
        if not _is_int(a.get("image_id")) or a["image_id"] not in images:
            problems.append(f"{where}: annotation {aid} refers to image {a.get('image_id')!r}, which is not listed")
            continue
        if not _is_int(a.get("category_id")) or a["category_id"] not in cat_ids:
            problems.append(f"{where}: annotation {aid} has unknown category {a.get('category_id')!r}")
        if a.get("iscrowd", 0) not in (0, 1) or isinstance(a.get("iscrowd", 0), bool):
            problems.append(f"{where}: annotation {aid} has 'iscrowd' other than 0 or 1")
        box = a.get("bbox")
        if not (isinstance(box, list) and len(box) == 4 and all(_is_num(v) for v in box)):
            problems.append(f"{where}: annotation {aid} needs 'bbox' [x, y, w, h] of finite numbers")
            continue
        x, y, bw, bh = box
        W, H = images[a["image_id"]]
        if bw <= 0 or bh <= 0:
            problems.append(f"{where}: annotation {aid} has an empty box {box}")
        elif W is not None and (x < -1e-6 or y < -1e-6 or x + bw > W + 1e-6 or y + bh > H + 1e-6):
            problems.append(f"{where}: annotation {aid} box {box} lies outside its {W}x{H} image {a['image_id']}")
    return problems


def read_split(root: str | os.PathLike, split: str) -> dict:
    """Read and check one split's COCO file; the first problem found is a DatasetError."""
    path = annotation_path(root, split)
    if not path.is_file():
        raise DatasetError(f"{root} has no split {split!r} ({path} is missing)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise DatasetError(f"{path} is not readable JSON: {e}") from None
    problems = split_problems(doc, split)
    if problems:
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        raise DatasetError(problems[0] + more)
    return doc


def dataset_splits(root: str | os.PathLike) -> list[str]:
    """The splits of a complete berrydata dataset, from its manifest (DatasetError otherwise)."""
    m = read_manifest(root)
    if m is None:
        raise DatasetError(f"{root} is not a berrydata dataset (no {MANIFEST})")
    if m.get("complete") is not True:
        raise DatasetError(f"{root} is not complete (an interrupted collection?); run its collect command again")
    try:  # an imported dataset lists its splits; a collected one has its recipe's
        return [str(s) for s in (m["splits"] if "splits" in m else m["recipe"]["dataset"]["splits"])]
    except (KeyError, TypeError):
        raise DatasetError(f"{root}/{MANIFEST} has no splits (recipe.dataset.splits)") from None


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from the image header, or None when it is not a readable image."""
    try:
        from PIL import Image

        with Image.open(path) as im:
            return im.size
    except Exception:
        return None


def check_dataset(root: str | os.PathLike, images: bool = True) -> list[str]:
    """Every problem of a dataset folder: manifest, COCO schema, files present, sizes, boxes, ids, counts."""
    root = Path(root)
    try:
        splits = dataset_splits(root)
    except DatasetError as e:
        return [str(e)]
    problems = []
    manifest = read_manifest(root)
    for split in splits:
        path = annotation_path(root, split)
        if not path.is_file():
            problems.append(f"split {split!r}: {path} is missing")
            continue
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
            problems.append(f"{path.name}: not readable JSON: {e}")
            continue
        found = split_problems(doc, split)
        problems += found
        if not isinstance(doc, dict) or not isinstance(doc.get("images"), list):
            continue
        if images:
            folder = image_dir(root, split)
            for img in doc["images"]:
                if not (isinstance(img, dict) and safe_relative(img.get("file_name")) and _is_int(img.get("width"))
                        and _is_int(img.get("height"))):
                    continue  # already reported by split_problems
                p = folder / img["file_name"]
                if not p.is_file():
                    problems.append(f"{split}: image file {img['file_name']} is missing")
                    continue
                size = image_size(p)
                if size is None:
                    problems.append(f"{split}: image file {img['file_name']} is not a readable image")
                elif size != (img["width"], img["height"]):
                    problems.append(f"{split}: image {img['file_name']} is {size[0]}x{size[1]}, "
                                    f"the annotations say {img['width']}x{img['height']}")
        counts = (manifest.get("counts") or {}).get(split) if isinstance(manifest.get("counts"), dict) else None
        if isinstance(counts, dict) and counts.get("images") != len(doc["images"]):
            problems.append(f"{split}: the manifest counts {counts.get('images')} images, the file holds {len(doc['images'])}")
    return problems
