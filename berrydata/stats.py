"""Dataset statistics: images and boxes per split and class, boxes per image, box sizes, visibility
(``dataset_stats``, of a dataset folder), and the hue filter's agreement with exact visibility
(``filter_agreement``, which ``output.finalize`` writes into the manifest)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .coco import dataset_splits, read_split

if TYPE_CHECKING:
    from .recipe import Recipe

__all__ = ["dataset_stats", "format_stats", "filter_agreement", "SIZE_EDGES", "VISIBLE_EDGES"]

SIZE_EDGES = (0, 8, 16, 32, 64, 128, 10**9)  # sqrt(box area) in pixels
VISIBLE_EDGES = tuple(np.round(np.linspace(0.0, 1.0, 11), 2).tolist())


def _hist(values, edges) -> list[int]:
    if not len(values):
        return [0] * (len(edges) - 1)
    h, _ = np.histogram(np.clip(values, edges[0], edges[-1]), bins=np.asarray(edges, float))
    return h.astype(int).tolist()


def dataset_stats(root) -> dict:
    """Statistics of a complete dataset (plain data, JSON-ready)."""
    out = {"splits": {}}
    for split in dataset_splits(root):
        doc = read_split(root, split)
        names = {c["id"]: c["name"] for c in doc["categories"]}
        anns = doc["annotations"]
        boxes = [a for a in anns if not a.get("iscrowd", 0)]
        per_image = {img["id"]: 0 for img in doc["images"]}
        for a in boxes:
            per_image[a["image_id"]] += 1
        n = np.array(list(per_image.values()), int)
        sizes = np.array([np.sqrt(a["bbox"][2] * a["bbox"][3]) for a in boxes], float)
        vis = np.array([a["visible_fraction"] for a in anns if "visible_fraction" in a], float)
        out["splits"][split] = {
            "images": len(doc["images"]),
            "plants": len({img["plant_id"] for img in doc["images"] if "plant_id" in img}),  # 0: photographs
            "boxes": len(boxes),
            "ignored": len(anns) - len(boxes),
            "per_class": {name: sum(1 for a in boxes if a["category_id"] == cid) for cid, name in names.items()},
            "boxes_per_image": {"mean": round(float(n.mean()), 3) if len(n) else 0.0,
                                "max": int(n.max()) if len(n) else 0,
                                "empty_images": int((n == 0).sum())},
            "box_size_px": {"edges": list(SIZE_EDGES[:-1]) + ["inf"], "counts": _hist(sizes, SIZE_EDGES),
                            "median": round(float(np.median(sizes)), 2) if len(sizes) else None},
            "visible_fraction": {"edges": list(VISIBLE_EDGES), "counts": _hist(vis, VISIBLE_EDGES)},
        }
    return out


def format_stats(st: dict) -> str:
    """The statistics as a text report."""
    lines = []
    for split, s in st["splits"].items():
        pc = ", ".join(f"{k} {v}" for k, v in s["per_class"].items())
        b = s["boxes_per_image"]
        of = f" of {s['plants']} plants" if s["plants"] else ""  # photographs have no plant ids
        lines.append(f"{split}: {s['images']} images{of}, {s['boxes']} boxes ({pc}), {s['ignored']} ignore regions")
        lines.append(f"  boxes per image: mean {b['mean']}, max {b['max']}, {b['empty_images']} images without a box")
        e, c = s["box_size_px"]["edges"], s["box_size_px"]["counts"]
        lines.append("  box size sqrt(w*h) px: " + "  ".join(f"[{e[k]},{e[k + 1]}) {c[k]}" for k in range(len(c)))
                     + f"   median {s['box_size_px']['median']}")
        e, c = s["visible_fraction"]["edges"], s["visible_fraction"]["counts"]
        if not sum(c):
            continue  # photographs: no visible fractions
        peak = max(c) if c and max(c) else 1
        lines.append("  visible fraction (all annotations, ignore regions included):")
        for k in range(len(c)):
            lines.append(f"    {e[k]:.1f}-{e[k + 1]:.1f} {c[k]:6d} " + "#" * int(round(40 * c[k] / peak)))
    return "\n".join(lines)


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
