"""The YOLOv2 region loss, numerically safe.

For each ground-truth box (not ``iscrowd``): the cell holding its centre and, in it, the anchor of the
best shape IoU are responsible. Terms (darknet's scales):

* coordinates (scale 1, times 2 - w h with w, h normalised): MSE of sigmoid(tx), sigmoid(ty) to the
  centre's offset in the cell and of tw, th to log(size / anchor);
* objectness of responsible predictions (scale 5): MSE of sigmoid(to) to the IoU of the predicted
  box with its ground truth (detached);
* no-object (scale 1): MSE of sigmoid(to) to 0 for all other predictions, skipped where a prediction
  already overlaps a ground-truth box (or an ignore region) by IoU > 0.6;
* classes (scale 1): cross-entropy of the responsible predictions' logits (darknet used MSE on the
  softmax; cross-entropy is the departure);
* prior matching (scale 0.01) while ``seen`` images < ``warmup_images`` (darknet: 12800): every
  prediction is pulled to its anchor at the cell centre.

Two departures, off by default (``LossConfig``): ``positive_iou`` > 0 makes every other anchor of the
cell whose shape IoU with the box reaches it responsible too (several positives per object, as the
YOLOv4/v5 assigners; YOLOv2 has one); ``box_loss="ciou"`` replaces the coordinate MSE by 1 - CIoU of
the decoded box with its ground truth (Zheng et al. 2020), at the same scale.

All sizes are clamped before exp/log; a non-finite loss raises ``FloatingPointError``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torchvision.ops import complete_box_iou_loss

from .boxes import box_iou, shape_iou
from .config import CONFIGS
from .model import TW_CLAMP, decode

__all__ = ["LossConfig", "Targets", "Assigned", "region_loss", "build_targets"]


@dataclass(frozen=True)
class LossConfig:
    coord_scale: float = 1.0
    object_scale: float = 5.0
    noobject_scale: float = 1.0
    class_scale: float = 1.0
    ignore_iou: float = 0.6
    prior_scale: float = 0.01
    warmup_images: int = 12800
    # YOLOv2's (the "yolov2" config's); berrydet train passes its TrainConfig's
    positive_iou: float = CONFIGS["yolov2"]["positive_iou"]  # 0: the best anchor only; else also every anchor of shape IoU >= this
    box_loss: str = CONFIGS["yolov2"]["box_loss"]  # "mse" or "ciou"


@dataclass
class Targets:
    """Ground truth of a batch: boxes (M, 4) xyxy pixels, classes (M,) 0-based, image index (M,), crowd (M,) bool."""

    boxes: torch.Tensor
    classes: torch.Tensor
    batch_index: torch.Tensor
    crowd: torch.Tensor

    def to(self, device):
        return Targets(self.boxes.to(device), self.classes.to(device), self.batch_index.to(device), self.crowd.to(device))


class Assigned(NamedTuple):
    """The responsible prediction of each non-crowd box (M of them) and what it should regress to."""

    batch_index: torch.Tensor  # (M,) image in the batch
    anchor: torch.Tensor  # (M,) anchor of the best shape IoU
    row: torch.Tensor  # (M,) grid row of the box centre
    col: torch.Tensor  # (M,) grid column of the box centre
    tx: torch.Tensor  # (M,) centre offset in the cell, in (0, 1)
    ty: torch.Tensor
    tw: torch.Tensor  # (M,) log(size / anchor), clamped
    th: torch.Tensor
    classes: torch.Tensor  # (M,) 0-based
    wh_norm: torch.Tensor  # (M, 2) box size over the image size
    boxes: torch.Tensor  # (M, 4) xyxy input pixels

    @property
    def index(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(batch_index, anchor, row, col): indexes (B, A, h, w, ...) tensors at the responsible predictions."""
        return self.batch_index, self.anchor, self.row, self.col


def build_targets(targets: Targets, anchors: torch.Tensor, grid: tuple[int, int], stride: int = 32,
                  positive_iou: float = 0.0) -> Assigned:
    """The responsible (image, anchor, row, col) of each non-crowd box and its regression targets: the
    anchor of the best shape IoU, and with ``positive_iou`` > 0 also every anchor whose shape IoU reaches
    it (one row per pair; best pairs first).
    """
    keep = ~targets.crowd
    boxes, classes, bi = targets.boxes[keep], targets.classes[keep], targets.batch_index[keep]
    h, w = grid
    cx = (boxes[:, 0] + boxes[:, 2]) / 2 / stride
    cy = (boxes[:, 1] + boxes[:, 3]) / 2 / stride
    bw = (boxes[:, 2] - boxes[:, 0]).clamp(min=1e-3) / stride
    bh = (boxes[:, 3] - boxes[:, 1]).clamp(min=1e-3) / stride
    gx = cx.floor().long().clamp(0, w - 1)
    gy = cy.floor().long().clamp(0, h - 1)
    ious = shape_iou(torch.stack([bw, bh], 1), anchors)
    a = ious.argmax(1)
    if positive_iou > 0 and len(boxes):
        extra = ious >= positive_iou
        extra[torch.arange(len(a), device=a.device), a] = False
        m, ea = torch.nonzero(extra, as_tuple=True)
        take = torch.cat([torch.arange(len(a), device=a.device), m])
        a = torch.cat([a, ea])
        boxes, classes, bi = boxes[take], classes[take], bi[take]
        cx, cy, bw, bh, gx, gy = (v[take] for v in (cx, cy, bw, bh, gx, gy))
    return Assigned(
        batch_index=bi, anchor=a, row=gy, col=gx,
        tx=(cx - gx).clamp(1e-4, 1 - 1e-4), ty=(cy - gy).clamp(1e-4, 1 - 1e-4),
        tw=torch.log(bw / anchors[a, 0]).clamp(-TW_CLAMP, TW_CLAMP),
        th=torch.log(bh / anchors[a, 1]).clamp(-TW_CLAMP, TW_CLAMP),
        classes=classes, wh_norm=torch.stack([bw / w, bh / h], 1), boxes=boxes)


def region_loss(raw: torch.Tensor, targets: Targets, anchors: torch.Tensor, seen: int = 10**9,
                cfg: LossConfig = LossConfig(), stride: int = 32) -> tuple[torch.Tensor, dict[str, float]]:
    """The loss of a batch (summed, divided by the batch size) and its terms as floats.

    raw: (B, A, h, w, 5 + C) from ``YOLO.forward``; targets in input pixels.
    """
    B, A, h, w, _ = raw.shape
    device = raw.device
    anchors = anchors.to(device)
    boxes, obj, _ = decode(raw, anchors, stride)  # (B, N, 4), (B, N)
    obj = obj.view(B, A, h, w)
    # -- no-object mask: everything, less predictions overlapping any box (crowd included) by > ignore_iou
    noobj = torch.ones(B, A, h, w, dtype=torch.bool, device=device)
    with torch.no_grad():
        for b in range(B):
            gt = targets.boxes[targets.batch_index == b]
            if len(gt):
                best = box_iou(boxes[b], gt).max(1).values.view(A, h, w)
                noobj[b] &= best <= cfg.ignore_iou
    t = build_targets(targets, anchors, (h, w), stride, cfg.positive_iou)
    noobj[t.index] = False
    terms = {}
    pred = raw[t.index]  # (M, 5 + C)
    pb = boxes.view(B, A, h, w, 4)[t.index]  # the responsible predictions' decoded boxes (with their gradient)
    scale = cfg.coord_scale * (2.0 - t.wh_norm[:, 0] * t.wh_norm[:, 1])
    if cfg.box_loss == "ciou":
        coord = (scale * complete_box_iou_loss(pb, t.boxes, reduction="none")).sum() if len(pb) else raw.sum() * 0
    else:
        coord = (scale * ((torch.sigmoid(pred[:, 0]) - t.tx) ** 2 + (torch.sigmoid(pred[:, 1]) - t.ty) ** 2
                          + (pred[:, 2] - t.tw) ** 2 + (pred[:, 3] - t.th) ** 2)).sum()
    with torch.no_grad():
        iou = box_iou(pb.detach(), t.boxes).diagonal() if len(pb) else pb.new_zeros(0)
    objl = cfg.object_scale * ((obj[t.index] - iou) ** 2).sum()
    noobjl = cfg.noobject_scale * (obj[noobj] ** 2).sum()
    clsl = cfg.class_scale * F.cross_entropy(pred[:, 5:], t.classes, reduction="sum") if len(pred) else raw.sum() * 0
    loss = coord + objl + noobjl + clsl
    if seen < cfg.warmup_images:
        prior = cfg.prior_scale * ((torch.sigmoid(raw[..., 0]) - 0.5) ** 2 + (torch.sigmoid(raw[..., 1]) - 0.5) ** 2
                                   + raw[..., 2] ** 2 + raw[..., 3] ** 2).sum()
        loss = loss + prior
        terms["prior"] = float(prior.detach()) / B
    loss = loss / B
    if not torch.isfinite(loss):
        raise FloatingPointError(f"the loss became {float(loss)} (lower the learning rate)")
    terms.update(coord=float(coord.detach()) / B, obj=float(objl.detach()) / B, noobj=float(noobjl.detach()) / B,
                 cls=float(clsl.detach()) / B)
    return loss, terms
