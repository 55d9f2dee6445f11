"""Calibration of the paper's hue heuristic against exact visibility (how ``annotate.HUE_RANGES`` was set).

``berrydata calibrate-hue`` renders plants of a recipe and

1. takes the pixels of unoccluded berries (visible_fraction >= 0.95) of each stage, leaving out
   the calyx and the achenes (pixels more than 30 deg of hue from the stage's flesh colour; 20 deg
   for the green stage), and reports the 5th-95th percentiles of hue (circular, about the stage's
   flesh hue) and saturation, widened by 3 deg and 0.03, and the 2nd percentile of value less
   0.05: the HSV range of each stage;
2. sweeps the hue-fraction threshold and reports the one whose keep/reject decisions agree best
   (F1) with exact visibility at the recipe's ``min_visible``, with its precision and recall.
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from .annotate import HUE_RANGES, hue_fraction, sphere_disc_mask, _pixel_window
from .plant import STAGES
from .recipe import Recipe

__all__ = ["calibrate_hue"]


def _stage_hue(stage) -> float:
    r, g, b = (c / 255.0 for c in stage.rgb)
    return colorsys.rgb_to_hsv(r, g, b)[0] * 360.0


def calibrate_hue(recipe: Recipe, plants: int, progress=None) -> dict:
    """Render ``plants`` plants of ``recipe`` and measure hue ranges and the best threshold."""
    from .render import render_views
    from .scene import Scene

    samples: dict[str, list[np.ndarray]] = {s.name: [] for s in STAGES}
    views = []
    scene = Scene(recipe.scene, leaflet_size=recipe.plant.leaflet_size)
    try:
        for pid in range(plants):
            for plant, _, cam, render, anns in render_views(recipe, scene, pid):
                hsv = cv2.cvtColor(render.rgb, cv2.COLOR_RGB2HSV)
                views.append((plant, cam, hsv, anns))
                for a in anns:
                    if a.visible_fraction < 0.95:
                        continue
                    px = hsv[render.berry_mask == a.berry_id]
                    samples[a.stage].append(px)
            if progress:
                progress(pid)
    finally:
        scene.close()
    ranges = {}
    for st in STAGES:
        if not samples[st.name]:
            ranges[st.name] = HUE_RANGES[st.name]
            continue
        px = np.concatenate(samples[st.name])
        h = px[:, 0].astype(float) * 2.0
        s = px[:, 1].astype(float) / 255.0
        v = px[:, 2].astype(float) / 255.0
        h0 = _stage_hue(st)
        dh = (h - h0 + 180.0) % 360.0 - 180.0
        keep = np.abs(dh) <= (20.0 if st.name == "green" else 30.0)
        dh, s, v = dh[keep], s[keep], v[keep]
        lo, hi = np.percentile(dh, [5, 95])
        slo, shi = np.percentile(s, [5, 95])
        vlo = np.percentile(v, 2)
        ranges[st.name] = (round(float((h0 + lo - 3.0) % 360.0), 1), round(float((h0 + hi + 3.0) % 360.0), 1),
                           round(float(max(0.0, slo - 0.03)), 2), round(float(min(1.0, shi + 0.03)), 2),
                           round(float(max(0.0, vlo - 0.05)), 2))
    # hue fractions under the measured ranges, for every in-frame berry
    vis, hue = [], []
    for plant, cam, hsv, anns in views:
        W, H = cam.size
        for a in anns:
            berry = plant.berries[a.berry_id]
            c = cam.to_camera(np.array([berry.center]))[0]
            window = _pixel_window(a.bbox_sphere, W, H)
            disc = sphere_disc_mask(c, berry.radius, cam.K, window)
            vis.append(a.visible_fraction)
            hue.append(hue_fraction(hsv, disc, window, a.stage, ranges))
    vis, hue = np.array(vis), np.array(hue)
    ref = vis >= recipe.annotate.min_visible
    best = None
    for t in np.round(np.arange(0.02, 0.61, 0.01), 2):
        k = hue >= t
        tp = float((k & ref).sum())
        p = tp / max(1.0, float(k.sum()))
        r = tp / max(1.0, float(ref.sum()))
        f1 = 2 * p * r / max(1e-9, p + r)
        if best is None or f1 > best["f1"]:
            best = {"min_hue": float(t), "precision": round(p, 4), "recall": round(r, 4), "f1": round(f1, 4)}
    return {"ranges": ranges, "berries": int(len(vis)), "min_visible": recipe.annotate.min_visible,
            "unoccluded_pixels": {k: int(sum(len(x) for x in v)) for k, v in samples.items()}, "best": best}
