"""Real photographs as berrydata datasets: ``berrydata import DIR --format yolo|coco --out OUT``.

An imported dataset is an ordinary berrydata dataset (``coco``'s layout: ``dataset.json``,
``annotations/instances_{split}.json``, ``images/{split}/``) that ``validate``, ``stats``, ``show``
and berrydet read unchanged. Its manifest says where it came from (``source``) instead of a recipe.

Sources:

* ``yolo``: a YOLO/Roboflow folder: ``data.yaml`` (``names``, and ``train``/``val``/``test`` image
  folders, relative to it), each image folder beside a ``labels`` folder of one ``.txt`` per image
  (``class cx cy w h`` normalised to [0, 1]; a polygon line ``class x1 y1 x2 y2 ...`` becomes the box
  around its points, as YOLO's own loaders do).
* ``coco``: a COCO detection file (images relative to its folder, or to ``images``), or a folder of
  split folders each holding a Roboflow ``_annotations.coco.json`` beside its images.

Splits are the source's (``valid`` is read as ``val``), or drawn afresh by ``seed`` over every image
(``fractions``). Class names come from the source, or from ``class_map`` (source class id or name ->
name). Categories named ``unripe`` and ``ripe`` keep berrydata's ids (1 and 2), so a detector trained
on rendered plants is scored on the photos class by class; when every mapped name is one of them the
dataset lists both, as a rendered dataset does. Images are copied byte for byte.

``partial_labels`` marks a dataset whose labels leave some objects out (a set that boxes only the red
berries, say): ``berrydet eval`` then reports the recall of the labelled objects as its headline and
says that precision is a lower bound.

Every problem of the source (a missing label file, a label file without an image, a box outside its
image, an unknown class id, an unreadable image) is a ``DatasetError`` naming the file, raised before
anything is written; the output is built in a temporary folder beside ``out`` and moved into place
complete, so no half-written dataset is ever taken for a finished one.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from . import __version__
from .coco import FORMAT, MANIFEST, annotation_path, coco_document, image_dir, image_size, split_problems
from .errors import DatasetError
from .plant import CATEGORIES

__all__ = ["import_dataset", "parse_class_map", "parse_splits", "FORMATS", "IMAGE_EXTENSIONS"]

FORMATS = ("yolo", "coco")
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".webp")
SPLIT_ALIASES = {"valid": "val", "validation": "val"}
BOX_TOLERANCE = 1e-3  # normalised coordinates this far outside [0, 1] are rounding, clipped; farther: refused


def parse_class_map(text: str | None) -> dict[str, str]:
    """``"0=ripe,1=unripe"`` -> {"0": "ripe", "1": "unripe"} (source class id or name -> name)."""
    if not text:
        return {}
    out = {}
    for part in text.split(","):
        key, sep, name = part.partition("=")
        if not sep or not key.strip() or not name.strip():
            raise DatasetError(f"--map takes SOURCE=NAME pairs separated by commas (e.g. 0=ripe), got {part!r}")
        out[key.strip()] = name.strip()
    return out


def parse_splits(text: str | None) -> dict[str, float] | None:
    """``"train=0.7,val=0.3"`` -> {"train": 0.7, "val": 0.3}; None or "" -> None (the source's splits)."""
    if not text:
        return None
    out = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key.strip():
            raise DatasetError(f"--splits takes NAME=FRACTION pairs (e.g. train=0.7,val=0.3), got {part!r}")
    return out


# ---------------------------------------------------------------------------------------------
# reading a source: a list of (split, image path, [(source class, (x0, y0, x1, y1) pixels)])
# ---------------------------------------------------------------------------------------------
def _yaml_value(raw: str):
    """A data.yaml scalar or flow list (YOLO's files use nothing more)."""
    raw = raw.strip()
    if raw.startswith("[") and raw.endswith("]"):
        return [v.strip().strip("'\"") for v in raw[1:-1].split(",") if v.strip()]
    return raw.strip("'\"")


def _read_data_yaml(path: Path) -> dict:
    """The keys of a YOLO data.yaml that matter here: split folders and ``names`` (a list, or a block
    mapping ``0: name``), read without a YAML library."""
    out: dict = {}
    block = None
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path} is not readable: {e}") from None
    for line in lines:
        text = line.split("#", 1)[0].rstrip()
        if not text.strip():
            continue
        if line[:1].isspace() and block == "names":
            key, sep, value = text.strip().partition(":")
            if sep and key.strip().isdigit():
                out.setdefault("names", {})[int(key)] = value.strip().strip("'\"")
            continue
        key, sep, value = text.partition(":")
        if not sep:
            continue
        key, value = key.strip(), value.strip()
        block = key if not value else None
        if value:
            out[key] = _yaml_value(value)
    names = out.get("names")
    if isinstance(names, dict):
        out["names"] = [names[k] for k in sorted(names)]
    if not isinstance(out.get("names"), list) or not out["names"]:
        raise DatasetError(f"{path} lists no class names ('names')")
    return out


def _images_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS)


def _size(path: Path) -> tuple[int, int]:
    size = image_size(path)
    if size is None:
        raise DatasetError(f"{path} is not a readable image")
    return size


def _yolo_boxes(label: Path, w: int, h: int, nc: int) -> list[tuple[int, tuple[float, float, float, float]]]:
    boxes = []
    try:
        text = label.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{label} is not readable: {e}") from None
    for k, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        try:
            cls, values = int(parts[0]), [float(v) for v in parts[1:]]
        except ValueError:
            raise DatasetError(f"{label}:{k}: not 'class cx cy w h' numbers: {line.strip()!r}") from None
        if not 0 <= cls < nc:
            raise DatasetError(f"{label}:{k}: class id {cls} is not one of data.yaml's {nc} classes")
        if len(values) == 4:
            cx, cy, bw, bh = values
            x0, y0, x1, y1 = cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2
        elif len(values) >= 6 and len(values) % 2 == 0:  # a polygon: the box around its points
            xs, ys = values[0::2], values[1::2]
            x0, y0, x1, y1 = min(xs), min(ys), max(xs), max(ys)
        else:
            raise DatasetError(f"{label}:{k}: {len(values)} coordinates: neither a box (4) nor a polygon (even, >= 6)")
        if not all(np.isfinite([x0, y0, x1, y1])) or min(x0, y0) < -BOX_TOLERANCE or max(x1, y1) > 1 + BOX_TOLERANCE:
            raise DatasetError(f"{label}:{k}: the box lies outside the image (normalised {x0:.4f} {y0:.4f} {x1:.4f} "
                               f"{y1:.4f})")
        x0, y0, x1, y1 = (min(max(v, 0.0), 1.0) for v in (x0, y0, x1, y1))
        if x1 <= x0 or y1 <= y0:
            raise DatasetError(f"{label}:{k}: an empty box")
        boxes.append((cls, (x0 * w, y0 * h, x1 * w, y1 * h)))
    return boxes


def _labels_for(images: Path) -> Path:
    """YOLO's rule: the labels of .../images/... are in .../labels/... (the last "images" in the path
    replaced); images in a folder of another name have their labels beside them."""
    parts = list(images.parts)
    for k in range(len(parts) - 1, -1, -1):
        if parts[k] == "images":
            parts[k] = "labels"
            return Path(*parts)
    return images


def _read_yolo(src: Path, missing_labels: str):
    yaml = src / "data.yaml" if src.is_dir() else src
    if not yaml.is_file():
        raise DatasetError(f"{src} has no data.yaml (a YOLO/Roboflow folder: data.yaml, images/, labels/)")
    meta = _read_data_yaml(yaml)
    names = [str(n) for n in meta["names"]]
    base = yaml.parent
    if isinstance(meta.get("path"), str) and meta["path"]:  # Ultralytics: split folders are relative to it
        p = Path(meta["path"])
        p = p if p.is_absolute() else yaml.parent / p
        base = p if p.is_dir() else yaml.parent  # a folder that moved: its data.yaml's own folder
    items = []
    for key in ("train", "val", "test"):
        rel = meta.get(key)
        if not rel or not isinstance(rel, str):
            continue
        folder = (base / rel).resolve()
        if not folder.is_dir():
            alt = yaml.parent / Path(rel).parent.name / Path(rel).name  # Roboflow's "../train/images"
            if not alt.is_dir():
                raise DatasetError(f"{yaml}: the {key} folder {rel} does not exist")
            folder = alt.resolve()
        labels = _labels_for(folder)
        images = _images_in(folder)
        stems = {p.stem for p in images}
        if labels.is_dir():
            for txt in sorted(labels.glob("*.txt")):
                if txt.stem not in stems:
                    raise DatasetError(f"{txt}: a label file without an image in {folder}")
        for img in images:
            w, h = _size(img)
            label = labels / f"{img.stem}.txt"
            if label.is_file():
                boxes = _yolo_boxes(label, w, h, len(names))
            elif missing_labels == "empty":
                boxes = []
            else:
                raise DatasetError(f"{img}: no label file {label.name} in {labels} (give --missing-labels empty if "
                                   "an image without one has no objects)")
            items.append((key, img, w, h, boxes))
    if not items:
        raise DatasetError(f"{yaml} names no train/val/test image folder with images")
    return names, items


def _coco_files(src: Path) -> list[tuple[str, Path]]:
    if src.is_file():
        return [("all", src)]
    found = [(SPLIT_ALIASES.get(d.name, d.name), d / "_annotations.coco.json") for d in sorted(src.iterdir())
             if (d / "_annotations.coco.json").is_file()]
    if not found:
        raise DatasetError(f"{src} is neither a COCO file nor a folder of split folders with _annotations.coco.json")
    return found


def _read_coco(src: Path, images_root: Path | None):
    names_by_id: dict[int, str] = {}
    items = []
    for split, path in _coco_files(src):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise DatasetError(f"{path} is not readable JSON: {e}") from None
        problems = split_problems(doc, split)
        if problems:
            raise DatasetError(f"{path}: " + problems[0].split(": ", 1)[-1])
        for c in doc["categories"]:
            if names_by_id.setdefault(c["id"], c["name"]) != c["name"]:
                raise DatasetError(f"{path}: category id {c['id']} is {c['name']!r} here, {names_by_id[c['id']]!r} "
                                   "in another split")
        by_image: dict[int, list] = {}
        for a in doc["annotations"]:
            if a.get("iscrowd", 0):
                continue
            x, y, bw, bh = a["bbox"]
            by_image.setdefault(a["image_id"], []).append((a["category_id"], (x, y, x + bw, y + bh)))
        root = images_root or path.parent
        for img in doc["images"]:
            p = root / img["file_name"]
            if not p.is_file():
                raise DatasetError(f"{path}: image {img['file_name']} is missing from {root}")
            w, h = _size(p)
            if (w, h) != (img["width"], img["height"]):
                raise DatasetError(f"{p} is {w}x{h}, {path.name} says {img['width']}x{img['height']}")
            items.append((split, p, w, h, by_image.get(img["id"], [])))
    ids = sorted(names_by_id)
    return ids, [names_by_id[i] for i in ids], items


# ---------------------------------------------------------------------------------------------
# writing the dataset
# ---------------------------------------------------------------------------------------------
def _categories(names: list[str]) -> list[dict]:
    known = {c["name"]: c for c in CATEGORIES}
    wanted = list(dict.fromkeys(names))
    if all(n in known for n in wanted):
        return [dict(c) for c in CATEGORIES]
    cats, next_id = [], max(c["id"] for c in CATEGORIES) + 1
    for n in wanted:
        if n in known:
            cats.append(dict(known[n]))
        else:
            cats.append({"id": next_id, "name": n, "supercategory": "object"})
            next_id += 1
    return sorted(cats, key=lambda c: c["id"])


def _assign(items: list, fractions: dict[str, float] | None, seed: int) -> list:
    if not fractions:
        return [(SPLIT_ALIASES.get(s, s), *rest) for s, *rest in items]
    names, fr = list(fractions), np.array(list(fractions.values()), float)
    if (fr < 0).any() or not np.isclose(fr.sum(), 1.0):
        raise DatasetError(f"--splits fractions must be >= 0 and sum to 1, got {fractions}")
    order = np.random.default_rng(np.random.SeedSequence([seed, 11])).permutation(len(items))
    counts = np.floor(fr * len(items)).astype(int)
    for k in np.argsort(-(fr * len(items) - counts), kind="stable")[: len(items) - counts.sum()]:
        counts[k] += 1
    split_of = np.empty(len(items), object)
    start = 0
    for name, n in zip(names, counts):
        split_of[order[start:start + n]] = name
        start += n
    return [(split_of[k], *items[k][1:]) for k in range(len(items))]


def import_dataset(src: str | os.PathLike, out: str | os.PathLike, fmt: str = "yolo",
                   class_map: dict[str, str] | None = None, fractions: dict[str, float] | None = None,
                   seed: int = 0, partial_labels: bool = False, missing_labels: str = "refuse",
                   images: str | os.PathLike | None = None, name: str | None = None, overwrite: bool = False) -> dict:
    """Import the photographs of ``src`` (``fmt``: "yolo" or "coco") as a berrydata dataset in ``out``;
    returns its manifest. See the module docstring for the sources, splits, classes and errors."""
    src, out = Path(src), Path(out)
    if fmt not in FORMATS:
        raise DatasetError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if missing_labels not in ("refuse", "empty"):
        raise DatasetError(f"--missing-labels must be refuse or empty, got {missing_labels!r}")
    if not src.exists():
        raise DatasetError(f"{src} does not exist")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise DatasetError(f"{out} is not empty: choose another --out (or --overwrite)")
    class_map = dict(class_map or {})
    if fmt == "yolo":
        names, items = _read_yolo(src, missing_labels)
        ids = list(range(len(names)))
    else:
        ids, names, items = _read_coco(src, Path(images) if images else None)
        if any(split == "all" for split, *_ in items) and not fractions:
            raise DatasetError(f"{src} is one COCO file: give --splits (e.g. train=0.7,val=0.15,test=0.15)")
    source_names = {str(i): n for i, n in zip(ids, names)}
    unknown = [k for k in class_map if k not in source_names and k not in names]
    if unknown:
        raise DatasetError(f"--map names source class {unknown[0]!r}, which {src} does not have "
                           f"(its classes: {', '.join(f'{i}={n}' for i, n in source_names.items())})")
    mapped = {}
    for i, n in source_names.items():
        mapped[i] = class_map.get(i, class_map.get(n, n))
    used = sorted({str(c) for *_, boxes in items for c, _ in boxes})
    cats = _categories([mapped[i] for i in used] or list(mapped.values()))
    cat_id = {c["name"]: c["id"] for c in cats}
    items = _assign(items, fractions, seed)
    split_names = list(dict.fromkeys(s for s, *_ in items))
    order = {s: k for k, s in enumerate(("train", "val", "test"))}
    split_names.sort(key=lambda s: (order.get(s, 99), s))
    base = (src if src.is_dir() else src.parent).resolve()  # what the images' source_file is relative to
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.importing-", dir=out.parent))
    try:
        docs = {s: ([], []) for s in split_names}
        next_id = 1
        for split, path, w, h, boxes in items:
            folder = image_dir(tmp, split)
            folder.mkdir(parents=True, exist_ok=True)
            if (folder / path.name).exists():
                raise DatasetError(f"two images of split {split!r} are named {path.name}")
            shutil.copyfile(path, folder / path.name)
            imgs, anns = docs[split]
            imgs.append({"id": next_id, "file_name": path.name, "width": w, "height": h,
                         "source_file": Path(os.path.relpath(path, base)).as_posix()})
            for cls, (x0, y0, x1, y1) in boxes:
                box = [round(x0, 3), round(y0, 3), round(x1 - x0, 3), round(y1 - y0, 3)]
                anns.append({"id": len(anns) + 1, "image_id": next_id, "category_id": cat_id[mapped[str(cls)]],
                             "bbox": box, "area": round(box[2] * box[3], 3), "iscrowd": 0})
            next_id += 1
        counts = {}
        for split, (imgs, anns) in docs.items():
            info = {"description": f"berrydata import of {src.name}", "version": __version__, "year": 2026,
                    "contributor": f"imported from {fmt}", "seed": seed, "split": split}
            path = annotation_path(tmp, split)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(coco_document(info, imgs, anns, cats)), encoding="utf-8")
            counts[split] = {"images": len(imgs), "annotations": len(anns), "ignored": 0,
                             "per_category": {c["name"]: sum(1 for a in anns if a["category_id"] == c["id"])
                                              for c in cats}}
        manifest = {"format": FORMAT, "complete": True, "name": name or src.stem, "version": __version__,
                    "seed": seed, "kind": "imported", "partial_labels": bool(partial_labels),
                    "splits": split_names,
                    "source": {"format": fmt, "path": str(src), "classes": source_names, "map": class_map,
                               "splits": "drawn by seed" if fractions else "as given",
                               "fractions": fractions, "missing_labels": missing_labels},
                    "counts": counts, "num_images": sum(c["images"] for c in counts.values())}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2), encoding="utf-8")
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest
