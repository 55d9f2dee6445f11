"""Anchor boxes by k-means with the 1 - IoU distance (YOLOv2), on box shapes only.

Shapes are (w, h) centred at the origin (``boxes.shape_iou``). Anchors are returned in grid cells of
the model's stride (32 px), sorted by area.
"""

from __future__ import annotations

import numpy as np

from .boxes import shape_iou
from .config import NUM_ANCHORS

__all__ = ["kmeans_anchors", "mean_best_iou"]


def mean_best_iou(wh: np.ndarray, anchors: np.ndarray) -> float:
    """Mean over boxes of the IoU with their best anchor (the k-means objective)."""
    return float(shape_iou(wh, anchors).max(1).mean())


def kmeans_anchors(wh: np.ndarray, k: int = NUM_ANCHORS, seed: int = 0, iters: int = 300, stride: float = 32.0,
                   restarts: int = 5) -> np.ndarray:
    """k anchors (k, 2) in grid cells from box sizes wh (N, 2) in pixels; the best of ``restarts`` runs.

    Initialised by k-means++ on the 1 - IoU distance; each centre is the median of its members.
    """
    wh = np.asarray(wh, float).reshape(-1, 2)
    wh = wh[(wh > 0).all(1)]
    if len(wh) < k:
        raise ValueError(f"k-means needs at least {k} boxes, got {len(wh)}")
    rng = np.random.default_rng(seed)
    best, best_fit = None, -1.0
    for _ in range(restarts):
        centres = wh[[rng.integers(len(wh))]]
        while len(centres) < k:  # k-means++
            d = 1.0 - shape_iou(wh, centres).max(1)
            p = d ** 2
            p = p / p.sum() if p.sum() > 0 else np.full(len(wh), 1.0 / len(wh))
            centres = np.vstack([centres, wh[rng.choice(len(wh), p=p)]])
        for _ in range(iters):
            assign = shape_iou(wh, centres).argmax(1)
            new = np.array([np.median(wh[assign == j], 0) if (assign == j).any() else centres[j] for j in range(k)])
            if np.allclose(new, centres):
                break
            centres = new
        fit = mean_best_iou(wh, centres)
        if fit > best_fit:
            best, best_fit = centres, fit
    order = np.argsort(best[:, 0] * best[:, 1])
    return best[order] / stride
