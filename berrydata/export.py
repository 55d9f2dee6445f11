"""Export to other formats. YOLO/darknet: ``class cx cy w h`` normalised, one txt per image."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from .atomic import atomic_open, atomic_write_bytes
from .coco import dataset_splits, image_dir, read_split
from .errors import DatasetError

__all__ = ["export_yolo"]


def _link_or_copy(src: Path, dst: Path) -> None:
    """Hard-link ``src`` at ``dst``, else copy it (data and metadata, as ``shutil.copy2``) atomically:
    a killed export never leaves a part of an image under an image's name."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.exists():
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:
        with open(src, "rb") as f, atomic_open(dst, "wb") as g:
            shutil.copyfileobj(f, g)
        shutil.copystat(src, dst)


def export_yolo(root, out, overwrite: bool = False) -> dict:
    """Write ``out``/images/{split}, ``out``/labels/{split} and ``out``/data.yaml for YOLO trainers.

    Classes are numbered in category order (0 unripe, 1 ripe: the original's darknet classes);
    ignore regions (iscrowd) are left out; images are hard-linked where possible, else copied.
    """
    root, out = Path(root), Path(out)
    splits = dataset_splits(root)
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise DatasetError(f"--out {out} is not empty; pass --overwrite to replace its images/, labels/ and data.yaml")
        for sub in ("images", "labels"):
            shutil.rmtree(out / sub, ignore_errors=True)
    counts = {}
    names = None
    for split in splits:
        doc = read_split(root, split)
        cats = sorted(doc["categories"], key=lambda c: c["id"])
        if names is None:
            names = [c["name"] for c in cats]
        index = {c["id"]: k for k, c in enumerate(cats)}
        by_image: dict[int, list[dict]] = {}
        for a in doc["annotations"]:
            if not a.get("iscrowd", 0):
                by_image.setdefault(a["image_id"], []).append(a)
        n_labels = 0
        for img in doc["images"]:
            W, H = img["width"], img["height"]
            rows = []
            for a in by_image.get(img["id"], []):
                x, y, w, h = a["bbox"]
                rows.append(f"{index[a['category_id']]} {(x + w / 2) / W:.6f} {(y + h / 2) / H:.6f} {w / W:.6f} {h / H:.6f}")
            n_labels += len(rows)
            _link_or_copy(image_dir(root, split) / img["file_name"], out / "images" / split / img["file_name"])
            stem = Path(img["file_name"]).with_suffix(".txt")
            atomic_write_bytes(out / "labels" / split / stem, ("\n".join(rows) + ("\n" if rows else "")).encode())
        counts[split] = {"images": len(doc["images"]), "labels": n_labels}
    yaml = [f"# exported by berrydata from {root.resolve()}", f"path: {out.resolve()}"]
    yaml += [f"{s}: images/{s}" for s in splits]
    yaml += [f"nc: {len(names or [])}", "names: [" + ", ".join(names or []) + "]"]
    atomic_write_bytes(out / "data.yaml", ("\n".join(yaml) + "\n").encode())
    return counts
