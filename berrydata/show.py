"""Contact sheets: dataset images with their boxes drawn, for people to look at.

Colours per class (ripe red, unripe cyan), ignore regions (iscrowd = 1) dashed, and each box's
visible fraction written beside it.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from .atomic import atomic_write_bytes
from .coco import annotation_path, image_dir, read_manifest
from .errors import DatasetError

__all__ = ["draw_annotations", "contact_sheet", "compare_renderers"]


_CATEGORY_COLOURS_BGR = {1: (40, 230, 255), 2: (40, 40, 255)}  # unripe yellow, ripe red


def _dashed_rect(img, p0, p1, colour, dash=4):
    x0, y0 = p0
    x1, y1 = p1
    for (a, b) in (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))):
        a, b = np.array(a, float), np.array(b, float)
        n = max(1, int(np.linalg.norm(b - a) // dash))
        for k in range(0, n, 2):
            s = a + (b - a) * k / n
            e = a + (b - a) * min(n, k + 1) / n
            cv2.line(img, tuple(int(round(v)) for v in s), tuple(int(round(v)) for v in e), colour, 1, cv2.LINE_AA)


def draw_annotations(bgr: np.ndarray, annotations: list[dict], scale: float = 1.0) -> np.ndarray:
    """Draw COCO annotations on a BGR image (returns a new, possibly scaled, image)."""
    img = cv2.resize(bgr, None, fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR) if scale != 1 else bgr.copy()
    for a in annotations:
        x, y, w, h = (v * scale for v in a["bbox"])
        colour = _CATEGORY_COLOURS_BGR.get(a["category_id"], (255, 255, 255))
        p0, p1 = (int(round(x)), int(round(y))), (int(round(x + w)), int(round(y + h)))
        if a.get("iscrowd"):
            _dashed_rect(img, p0, p1, colour)
        else:
            cv2.rectangle(img, p0, p1, colour, 1, cv2.LINE_AA)
        if "visible_fraction" in a:
            cv2.putText(img, f"{a['visible_fraction']:.2f}", (p0[0], max(8, p0[1] - 2)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.3 * max(1.0, scale), colour, 1, cv2.LINE_AA)
    return img


def _write_png(out, sheet: np.ndarray) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", sheet)
    atomic_write_bytes(out, buf.tobytes())
    return out


def compare_renderers(recipe, out: str | Path, views: int = 4, tile: int = 320) -> list[dict]:
    """A PNG of the recipe's first ``views`` views rendered by both backends, side by side.

    Row k: view k (plant k // num_views ... in collect's order, with collect's seeds): tiny | gl |
    |gl - tiny| x 4, boxes of both annotations drawn. Returns per view the mean absolute RGB difference
    (grey levels), the share of pixels where both agree on sky or not and on the berry, and the
    berries kept by each backend.
    """
    from dataclasses import replace

    from .annotate import annotate_view
    from .render import plant_world, view_camera
    from .scene import Scene
    from .seeds import view_rng

    def coco(anns):
        return [{"bbox": [a.bbox_sphere[0], a.bbox_sphere[1], a.bbox_sphere[2] - a.bbox_sphere[0],
                          a.bbox_sphere[3] - a.bbox_sphere[1]], "category_id": a.category_id,
                 "iscrowd": int(not a.keep), "visible_fraction": a.visible_fraction} for a in anns]

    ds = recipe.dataset
    scenes: dict = {}
    rows, stats = [], []
    try:
        for r in ("tiny", "gl"):
            scenes[r] = Scene(replace(recipe.scene, renderer=r), leaflet_size=recipe.plant.leaflet_size)
        for k in range(views):
            pid, vid = divmod(k, ds.num_views)
            if vid == 0:
                plant, look = plant_world(recipe, pid)
                for sc in scenes.values():
                    sc.set_plant(plant, look)
            got = {}
            for name, sc in scenes.items():
                rng = view_rng(ds.seed, pid, vid)  # the same pose, lighting and noise for both
                cam = view_camera(recipe, pid, vid, rng)
                r = sc.render(cam, rng)
                got[name] = (r, annotate_view(plant, cam, r.rgb, r.berry_mask, sc.berry_meshes, recipe.annotate))
            (rt, at), (rg, ag) = got["tiny"], got["gl"]
            scale = tile / max(rt.rgb.shape[:2])
            diff = np.abs(rt.rgb.astype(np.int16) - rg.rgb.astype(np.int16)).max(2)
            heat = cv2.applyColorMap(np.clip(diff * 4, 0, 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
            tiles = [draw_annotations(np.ascontiguousarray(rt.rgb[..., ::-1]), coco(at), scale),
                     draw_annotations(np.ascontiguousarray(rg.rgb[..., ::-1]), coco(ag), scale),
                     cv2.resize(heat, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)]
            for t, label in zip(tiles, ("tiny", "gl", "|gl - tiny| x4")):
                cv2.putText(t, f"{label}  plant {pid} view {vid}", (4, t.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX,
                            0.4, (255, 255, 255), 1, cv2.LINE_AA)
            rows.append(np.hstack(tiles))
            stats.append({"plant_id": pid, "view_id": vid,
                          "mean_abs_rgb_difference": round(float(np.abs(rt.rgb.astype(int) - rg.rgb.astype(int)).mean()), 3),
                          "id_agreement": round(float((((rt.seg >= 0) == (rg.seg >= 0))
                                                       & (rt.berry_mask == rg.berry_mask)).mean()), 5),
                          "kept_tiny": sum(a.keep for a in at), "kept_gl": sum(a.keep for a in ag)})
    finally:
        for sc in scenes.values():
            sc.close()
    _write_png(out, np.vstack(rows))
    return stats


def contact_sheet(root: str | Path, out: str | Path, split: str = "train", n: int = 12, cols: int = 4,
                  tile: int = 320) -> Path:
    """Write a PNG grid of ``n`` images of ``split``, spread evenly over it, with their boxes drawn."""
    root = Path(root)
    if read_manifest(root) is None:
        raise DatasetError(f"{root} is not a berrydata dataset (no dataset.json)")
    path = annotation_path(root, split)
    if not path.is_file():
        raise DatasetError(f"{root} has no split {split!r} ({path} is missing)")
    doc = json.loads(path.read_text(encoding="utf-8"))
    by_image: dict[int, list[dict]] = {}
    for a in doc["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    tiles = []
    images = doc["images"]
    picks = sorted(set(np.linspace(0, len(images) - 1, min(n, len(images))).round().astype(int).tolist())) if images else []
    for img in (images[i] for i in picks):
        bgr = cv2.imread(str(image_dir(root, split) / img["file_name"]))
        if bgr is None:
            raise DatasetError(f"cannot read image {img['file_name']} of split {split!r}")
        scale = tile / max(img["width"], img["height"])
        t = draw_annotations(bgr, by_image.get(img["id"], []), scale)
        label = f"plant {img['plant_id']} view {img['view_id']}" if "plant_id" in img else img["file_name"][:40]
        cv2.putText(t, label, (4, t.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(t)
    if not tiles:
        raise DatasetError(f"split {split!r} of {root} has no images")
    h, w = tiles[0].shape[:2]
    rows = (len(tiles) + cols - 1) // cols
    sheet = np.zeros((rows * h, cols * w, 3), np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        sheet[r * h:r * h + t.shape[0], c * w:c * w + t.shape[1]] = t
    return _write_png(out, sheet)
