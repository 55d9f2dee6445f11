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

All sizes are clamped before exp/log; a non-finite loss raises ``FloatingPointError``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torchvision.ops import box_iou

from .model import TW_CLAMP, decode

__all__ = ["LossConfig", "Targets", "region_loss", "build_targets"]


@dataclass(frozen=True)
class LossConfig:
    coord_scale: float = 1.0
    object_scale: float = 5.0
    noobject_scale: float = 1.0
    class_scale: float = 1.0
    ignore_iou: float = 0.6
    prior_scale: float = 0.01
    warmup_images: int = 12800


@dataclass
class Targets:
    """Ground truth of a batch: boxes (M, 4) xyxy pixels, classes (M,) 0-based, image index (M,), crowd (M,) bool."""

    boxes: torch.Tensor
    classes: torch.Tensor
    batch_index: torch.Tensor
    crowd: torch.Tensor

    def to(self, device):
        return Targets(self.boxes.to(device), self.classes.to(device), self.batch_index.to(device), self.crowd.to(device))


def _shape_iou(wh: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    inter = torch.minimum(wh[:, None, 0], anchors[None, :, 0]) * torch.minimum(wh[:, None, 1], anchors[None, :, 1])
    return inter / (wh[:, None, 0] * wh[:, None, 1] + anchors[None, :, 0] * anchors[None, :, 1] - inter)


def build_targets(targets: Targets, anchors: torch.Tensor, grid: tuple[int, int], stride: int = 32):
    """Responsible (b, a, row, col) of each non-crowd box and its regression targets.

    Returns index tensors b, a, gy, gx (M,), targets tx, ty in (0, 1), tw, th (log), the class (M,),
    the box size normalised to the image (M, 2), and the boxes (M, 4). When two boxes claim the same
    prediction the later one wins.
    """
    keep = ~targets.crowd
    boxes = targets.boxes[keep]
    h, w = grid
    cx = (boxes[:, 0] + boxes[:, 2]) / 2 / stride
    cy = (boxes[:, 1] + boxes[:, 3]) / 2 / stride
    bw = (boxes[:, 2] - boxes[:, 0]).clamp(min=1e-3) / stride
    bh = (boxes[:, 3] - boxes[:, 1]).clamp(min=1e-3) / stride
    gx = cx.floor().long().clamp(0, w - 1)
    gy = cy.floor().long().clamp(0, h - 1)
    a = _shape_iou(torch.stack([bw, bh], 1), anchors).argmax(1)
    tx = (cx - gx).clamp(1e-4, 1 - 1e-4)
    ty = (cy - gy).clamp(1e-4, 1 - 1e-4)
    tw = torch.log(bw / anchors[a, 0]).clamp(-TW_CLAMP, TW_CLAMP)
    th = torch.log(bh / anchors[a, 1]).clamp(-TW_CLAMP, TW_CLAMP)
    wh_norm = torch.stack([bw / w, bh / h], 1)
    return (targets.batch_index[keep], a, gy, gx, tx, ty, tw, th, targets.classes[keep], wh_norm, boxes)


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
    bi, ai, gy, gx, tx, ty, tw, th, tcls, wh, gt_boxes = build_targets(targets, anchors, (h, w), stride)
    noobj[bi, ai, gy, gx] = False
    terms = {}
    pred = raw[bi, ai, gy, gx]  # (M, 5 + C)
    scale = cfg.coord_scale * (2.0 - wh[:, 0] * wh[:, 1])
    coord = (scale * ((torch.sigmoid(pred[:, 0]) - tx) ** 2 + (torch.sigmoid(pred[:, 1]) - ty) ** 2
                      + (pred[:, 2] - tw) ** 2 + (pred[:, 3] - th) ** 2)).sum()
    with torch.no_grad():
        pb = boxes.view(B, A, h, w, 4)[bi, ai, gy, gx]
        iou = box_iou(pb, gt_boxes).diagonal() if len(pb) else pb.new_zeros(0)
    objl = cfg.object_scale * ((obj[bi, ai, gy, gx] - iou) ** 2).sum()
    noobjl = cfg.noobject_scale * (obj[noobj] ** 2).sum()
    clsl = cfg.class_scale * F.cross_entropy(pred[:, 5:], tcls, reduction="sum") if len(pred) else raw.sum() * 0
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
