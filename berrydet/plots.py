"""Figures: the training curves (``results.png``) and the paper's precision-recall curves.

Drawn on a bare ``matplotlib.figure.Figure`` (pyplot is never imported, so a caller's backend and open
figures are left alone) and written atomically (``berrydata.atomic``).
"""

from __future__ import annotations

from pathlib import Path

from berrydata.atomic import atomic_open

__all__ = ["plot_history", "plot_pr", "detection_sheet"]


def _save(fig, path: str | Path, dpi: int) -> None:
    with atomic_open(path) as f:
        fig.savefig(f, format="png", dpi=dpi)


def plot_history(history: list[dict], path: str | Path) -> None:
    """Training loss terms and validation AP per epoch (the rows of ``results.csv``)."""
    from matplotlib.figure import Figure

    ep = [h["epoch"] for h in history]
    fig = Figure(figsize=(10, 4))
    ax = fig.subplots(1, 2)
    for k in ("loss", "coord", "obj", "noobj", "cls"):
        ax[0].plot(ep, [h[k] for h in history], label=k)
    ax[0].set_xlabel("epoch"), ax[0].set_ylabel("train loss / image"), ax[0].set_yscale("log"), ax[0].legend()
    for k in ("val_AP", "val_AP50", "val_ripe_AP50"):
        ax[1].plot(ep, [h[k] for h in history], label=k.replace("val_", ""))
    ax[1].set_xlabel("epoch"), ax[1].set_ylabel("validation"), ax[1].set_ylim(0, 1), ax[1].legend()
    fig.tight_layout()
    _save(fig, path, 100)


def plot_pr(pr: dict, path: str | Path, title: str = "") -> None:
    """One curve per IoU criterion, confidence swept along each (as the paper's Figure)."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 5))
    ax = fig.subplots()
    cmap = colormaps["viridis"]
    for i, t in enumerate(pr["ious"]):
        ax.plot(pr["recall"][i], pr["precision"][i], color=cmap(i / max(1, len(pr["ious"]) - 1)), label=f"IoU {t:.1f}")
    ax.set_xlabel("recall"), ax.set_ylabel("precision"), ax.set_xlim(0, 1), ax.set_ylim(0, 1.02)
    ax.set_title(title or "precision-recall")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path, 110)


def detection_sheet(detections: list[dict], doc: dict, images_root: str | Path, path: str | Path, tile: int = 160,
                    cols: int = 6, labelled: bool = True) -> int:
    """A PNG grid of crops around ``detections`` (COCO results of images in ``doc``, in the order given),
    each crop three times its box (at least 48 px of the image), the detection drawn yellow with its score
    and, with ``labelled``, the image's labelled boxes red. Returns the number of tiles. For reading the
    highest-scoring unmatched detections of a partially labelled set: are they unlabelled objects?"""
    import cv2
    import numpy as np

    from berrydata.atomic import atomic_write_bytes

    images = {i["id"]: i for i in doc["images"]}
    boxes: dict[int, list] = {}
    for a in doc["annotations"]:
        if not a.get("iscrowd", 0):
            boxes.setdefault(a["image_id"], []).append(a["bbox"])
    tiles, cache = [], {}
    for r in detections:
        img = images[r["image_id"]]
        if img["id"] not in cache:
            bgr = cv2.imread(str(Path(images_root) / img["file_name"]))
            if bgr is None:
                raise FileNotFoundError(f"cannot read {img['file_name']}")
            cache = {img["id"]: bgr}  # detections come sorted by score: keep one image at a time
        bgr = cache[img["id"]].copy()
        x, y, w, h = r["bbox"]
        if labelled:
            for bx, by, bw, bh in boxes.get(img["id"], []):
                cv2.rectangle(bgr, (int(bx), int(by)), (int(bx + bw), int(by + bh)), (40, 40, 230), 1)
        cv2.rectangle(bgr, (int(x), int(y)), (int(x + w), int(y + h)), (40, 230, 255), 1)
        side = max(48.0, 3.0 * max(w, h))
        cx, cy = x + w / 2, y + h / 2
        x0, y0 = int(max(0, cx - side / 2)), int(max(0, cy - side / 2))
        crop = bgr[y0:int(min(bgr.shape[0], cy + side / 2)), x0:int(min(bgr.shape[1], cx + side / 2))]
        t = cv2.resize(crop, (tile, tile), interpolation=cv2.INTER_AREA if crop.shape[0] > tile else cv2.INTER_CUBIC)
        cv2.putText(t, f"{r['score']:.2f}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(t)
    if not tiles:
        return 0
    rows = (len(tiles) + cols - 1) // cols
    sheet = np.zeros((rows * tile, cols * tile, 3), np.uint8)
    for k, t in enumerate(tiles):
        r_, c = divmod(k, cols)
        sheet[r_ * tile:(r_ + 1) * tile, c * tile:(c + 1) * tile] = t
    ok, png = cv2.imencode(".png", sheet)
    atomic_write_bytes(path, png.tobytes())
    return len(tiles)
