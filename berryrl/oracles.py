"""Reward oracles: "how confident is it that a ripe berry is in this frame?", one small object per source.

* ``TruthOracle``: exact visibility from the segmentation (each ripe berry in frame scores its visible
  fraction); fast, for ablations and tests.
* ``DetectorOracle``: the paper's scheme, a berrydet detector's ripe confidences (a checkpoint or an
  ONNX export, ``berrydet.Detector``) on the frame rendered at the detector's input size.
* ``Oracle``: the protocol any other source follows (``__call__`` and ``render_size``; ``batch`` and
  ``key`` optional, for one forward pass over several environments' frames: ``berryrl.env.step_many``).

``make_oracle`` turns what a user gives (``"truth"``, a path, a detector, an object) into one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from berrydata.annotate import berry_visibility
from berrydata.camera import Camera
from berrydata.scene import Render, Scene

from .errors import RLError

__all__ = ["Verdict", "Oracle", "TruthOracle", "DetectorOracle", "make_oracle", "box_features", "empty_verdict",
           "MIN_PICK_PIXELS", "RIPE"]

RIPE = 2  # berrydata's category id of ripe berries


@dataclass
class Verdict:
    """An oracle's answer for one frame: the maximum ripe confidence and the ripe boxes.

    boxes: (K, 4) xyxy in [0, 1] image units; scores: (K,) confidences.
    """

    confidence: float
    boxes: np.ndarray
    scores: np.ndarray


class Oracle(Protocol):
    """How confident is it that a ripe berry is in this frame?"""

    render_size: int | None  # the size it wants frames rendered at (None: any)

    def __call__(self, render: Render, camera: Camera, scene: Scene) -> Verdict: ...


def box_features(verdict: Verdict, k: int) -> np.ndarray:
    """The k highest-scoring boxes of a verdict as (cx, cy, w, h, score) in [0, 1], best first, zeros
    where there are fewer: (5k,) float32. What π5 steers by, as an observation."""
    out = np.zeros((k, 5), np.float32)
    order = np.argsort(-np.asarray(verdict.scores), kind="stable")[:k]
    for row, i in enumerate(order):
        x0, y0, x1, y1 = np.clip(verdict.boxes[i], 0.0, 1.0)
        out[row] = ((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0, min(max(float(verdict.scores[i]), 0.0), 1.0))
    return out.reshape(-1)


def empty_verdict() -> Verdict:
    return Verdict(0.0, np.zeros((0, 4), np.float32), np.zeros(0, np.float32))


MIN_PICK_PIXELS = 4   # a ripe berry with fewer visible pixels is too small to pick: it neither rewards
                      # under the truth oracle nor counts in info["visible_ripe"]


class TruthOracle:
    """Ground truth from exact visibility: each ripe berry in frame scores its visible fraction
    (segmentation pixels / unoccluded silhouette, as berrydata's annotation), so at P_thresh 0.6
    a reward means a ripe berry at least 60 % unoccluded. Berries with fewer than ``min_pixels``
    visible pixels do not count (too small to pick)."""

    render_size = None

    def __init__(self, min_pixels: int = MIN_PICK_PIXELS):
        self.min_pixels = int(min_pixels)
        self.key = ("truth", self.min_pixels)

    def __call__(self, render: Render, camera: Camera, scene: Scene) -> Verdict:
        vis = [v for v in berry_visibility(scene.plant, camera, render.berry_mask, scene.berry_meshes, RIPE)
               if v.visible_pixels >= self.min_pixels]
        if not vis:
            return empty_verdict()
        w, h = camera.size
        boxes = np.array([v.bbox_visible for v in vis], np.float32) / np.array([w, h, w, h], np.float32)
        scores = np.array([v.visible_fraction for v in vis], np.float32)
        return Verdict(float(scores.max()), boxes, scores)

    def batch(self, looks: list) -> list[Verdict]:
        """Verdicts for several (render, camera, scene) at once (one by one: nothing to batch)."""
        return [self(*look) for look in looks]


class DetectorOracle:
    """The paper's oracle: a berrydet detector's ripe confidences (objectness x class probability,
    after class-wise NMS) on the frame rendered at the detector's input size. One forward pass a
    frame, or one for several frames (``batch``); confidences below ``conf_thresh`` are not kept (the
    confidence is then reported as 0). ``input_size`` runs the detector at another input side than it
    was trained at (a multiple of 32; the frame is then rendered at that size)."""

    def __init__(self, detector, category: str = "ripe", conf_thresh: float = 0.01, device=None,
                 input_size: int | None = None):
        from berrydet import Detector

        if isinstance(detector, Detector):
            self.detector = detector
            if input_size is not None:
                self.detector = detector.at_size(input_size)
        else:
            self.detector = Detector.load(detector, device=device, img_size=input_size)
        if category not in self.detector.class_names:
            raise RLError(f"the detector has no class {category!r} (it has {', '.join(self.detector.class_names)})")
        self.category = self.detector.class_names.index(category)
        self.conf_thresh = conf_thresh
        self.render_size = self.detector.img_size
        self.key = ("detector", str(detector) if not isinstance(detector, Detector) else id(detector),
                    self.render_size, self.category, conf_thresh, str(self.detector.device))

    def __call__(self, render: Render, camera: Camera, scene: Scene) -> Verdict:
        return self.batch([(render, camera, scene)])[0]

    def batch(self, looks: list) -> list[Verdict]:
        """Verdicts for several (render, camera, scene) in one forward pass."""
        dets = self.detector.detect([r.rgb for r, _, _ in looks], conf_thresh=self.conf_thresh)
        out = []
        for (r, _, _), d in zip(looks, dets):
            keep = d.classes == self.category
            if not bool(keep.any()):
                out.append(empty_verdict())
                continue
            h, w = r.rgb.shape[:2]
            boxes = (d.boxes[keep].numpy() / np.array([w, h, w, h], np.float32)).clip(0, 1).astype(np.float32)
            scores = d.scores[keep].numpy().astype(np.float32)
            out.append(Verdict(float(scores.max()), boxes, scores))
        return out


def make_oracle(oracle, device=None, input_size: int | None = None) -> Oracle:
    """``"truth"``, a checkpoint path, a ``berrydet.Detector`` or an object with ``__call__`` and
    ``render_size``. ``device`` and ``input_size`` are a detector's (``DetectorOracle``)."""
    if isinstance(oracle, str):
        if oracle == "truth":
            if input_size is not None:
                raise RLError("an oracle input size is a detector's: the truth oracle has none")
            return TruthOracle()
        return DetectorOracle(oracle, device=device, input_size=input_size)
    try:
        from berrydet import Detector

        if isinstance(oracle, Detector):
            return DetectorOracle(oracle, device=device, input_size=input_size)
    except ImportError:  # pragma: no cover
        pass
    if callable(oracle) and hasattr(oracle, "render_size"):
        return oracle
    raise RLError(f"oracle must be 'truth', a detector checkpoint or an Oracle, got {oracle!r}")
