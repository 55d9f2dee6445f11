"""COCO output: the contract between berrydata and every COCO tool (pycocotools, torchvision, berrydet).

Layout of a dataset folder::

    DIR/dataset.json                          manifest: recipe, seed, version, counts, "complete"
    DIR/annotations/instances_{split}.json    one COCO file per split (train, val, test)
    DIR/images/{split}/p{plant:06d}_v{view:03d}.{jpg|png}

Every file is written atomically (a temporary file in the same folder, then ``os.replace``), and
the manifest is written first with ``"complete": false`` and last with ``"complete": true``: a folder
whose manifest is not complete is never taken for a finished dataset.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from .errors import DatasetError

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
    "coco_document",
]

MANIFEST = "dataset.json"
FORMAT = "berry-coco-1"  # the manifest's "format": bumped when the layout changes


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_json(path: str | os.PathLike, obj, indent: int | None = None) -> None:
    atomic_write_bytes(path, json.dumps(obj, indent=indent, separators=None if indent else (",", ":")).encode("utf-8"))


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


def coco_document(info: dict, images: list[dict], annotations: list[dict], categories) -> dict:
    """A COCO detection document (with RLE segmentations)."""
    return {
        "info": info,
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": [dict(c) for c in categories],
    }
