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

Departures, off by default (``LossConfig``): ``positive_iou`` > 0 makes every other anchor of the
cell whose shape IoU with the box reaches it responsible too (several positives per object, as the
YOLOv4/v5 assigners; YOLOv2 has one); ``box_loss="ciou"`` replaces the coordinate MSE by 1 - CIoU of
the decoded box with its ground truth (Zheng et al. 2020), at the same scale; ``obj_loss="bce"``
replaces the objectness MSE on sigmoid(to) by binary cross-entropy on its logit, to the same targets
and at the same scales (the IoU as a soft label, as YOLOv5's and the IoU-aware detectors' objectness);
``obj_loss="qfl"`` weights that cross-entropy by |target - sigmoid(to)|^2 (the quality focal loss of GFL,
Li et al. 2020: easy cells, most of the no-object ones, fall silent as under the squared error);
``cells=3`` makes the same anchors of the horizontal and the vertical neighbour nearest the centre
responsible too (YOLOv5's assignment: three cells a box), with the model's centre offsets reaching
half a cell beyond their own (``model.cell_offset`` at ``xy_scale`` 2); ``assign="task"`` chooses a
box's anchors by the predictions (``task_aligned``): in its cell(s), the anchor of the best shape IoU and
the ``task_topk`` - 1 others of the highest alignment metric s * u^6 (TOOD's, Feng et al. 2021: s the
predicted confidence of the box's class, u the IoU of the predicted box with it), instead of a fixed
shape-IoU threshold (``positive_iou`` is then unused). With a model of ``box_bins`` n > 0 (``model.decode``:
each side a distribution over 0 .. n - 1 grid cells from the cell's centre) the box term is the CIoU loss
of the decoded box plus ``dfl_scale`` times the distribution focal loss of each responsible prediction
(GFL's, Li et al. 2020; YOLOv8's weight, 1.5 against its box loss's 7.5), averaged over the four sides,
at the same per-box scale, in ``coord``: on each side the cross-entropy to the two bins around the target
distance, weighted by nearness (``dfl``); the prior-matching term is not applied (the distributions start
at the anchors' sizes, ``YOLO._init_head``).

All sizes are clamped before exp/log; a non-finite loss raises ``FloatingPointError``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torchvision.ops import complete_box_iou_loss

from .boxes import box_iou, paired_iou, shape_iou
from .config import CELLS_XY_SCALE, CONFIGS
from .model import TW_CLAMP, box_channels, cell_offset, decode, dfl_boxes, dfl_offset

__all__ = ["LossConfig", "Targets", "Assigned", "region_loss", "build_targets", "dfl", "dfl_targets"]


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
    obj_loss: str = CONFIGS["yolov2"]["obj_loss"]  # "mse", "bce" or "qfl"
    cells: int = CONFIGS["yolov2"]["cells"]  # 1: the centre's cell; 3: and its two nearest neighbours
    assign: str = CONFIGS["yolov2"]["assign"]  # "shape" (by shape IoU) or "task" (task_aligned)
    task_topk: int = 3  # with assign "task": anchors a box (the best by shape, and the most aligned others)
    dfl_scale: float = 0.2  # with a model of box_bins > 0: the distribution focal loss's weight beside CIoU's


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
    tx: torch.Tensor  # (M,) centre offset in the cell, in (0, 1) (in (-0.5, 1.5) in a neighbour cell)
    ty: torch.Tensor
    tw: torch.Tensor  # (M,) log(size / anchor), clamped
    th: torch.Tensor
    classes: torch.Tensor  # (M,) 0-based
    wh_norm: torch.Tensor  # (M, 2) box size over the image size
    boxes: torch.Tensor  # (M, 4) xyxy input pixels
    gt: torch.Tensor  # (M,) which non-crowd box of the batch the row is (0..boxes-1)
    best: torch.Tensor  # (M,) bool: the anchor of the best shape IoU (not an extra positive)

    @property
    def index(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(batch_index, anchor, row, col): indexes (B, A, h, w, ...) tensors at the responsible predictions."""
        return self.batch_index, self.anchor, self.row, self.col


def build_targets(targets: Targets, anchors: torch.Tensor, grid: tuple[int, int], stride: int = 32,
                  positive_iou: float = 0.0, cells: int = 1, every_anchor: bool = False) -> Assigned:
    """The responsible (image, anchor, row, col) of each non-crowd box and its regression targets: the
    anchor of the best shape IoU, and with ``positive_iou`` > 0 also every anchor whose shape IoU reaches
    it (with ``every_anchor``, every anchor: the candidates of ``task_aligned``) (one row per pair; best
    pairs first); with ``cells`` 3, each of those pairs also in the cell left or right of the centre's,
    whichever the centre is nearer, and in the cell above or below (none past the grid's edge), after
    the centre's rows.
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
    gt = torch.arange(len(a), device=a.device)
    best = torch.ones(len(a), dtype=torch.bool, device=a.device)
    if (positive_iou > 0 or every_anchor) and len(boxes):
        extra = torch.ones_like(ious, dtype=torch.bool) if every_anchor else ious >= positive_iou
        extra[torch.arange(len(a), device=a.device), a] = False
        m, ea = torch.nonzero(extra, as_tuple=True)
        take = torch.cat([torch.arange(len(a), device=a.device), m])
        a = torch.cat([a, ea])
        best = torch.cat([best, torch.zeros(len(m), dtype=torch.bool, device=a.device)])
        boxes, classes, bi, gt = boxes[take], classes[take], bi[take], gt[take]
        cx, cy, bw, bh, gx, gy = (v[take] for v in (cx, cy, bw, bh, gx, gy))
    lo, hi = 1e-4, 1 - 1e-4
    if cells == 3 and len(boxes):
        # the neighbour nearest the centre along x (left below half a cell, right from it), then along y
        nx = torch.where(cx - gx < 0.5, gx - 1, gx + 1)
        ny = torch.where(cy - gy < 0.5, gy - 1, gy + 1)
        inx, iny = (nx >= 0) & (nx < w), (ny >= 0) & (ny < h)
        sel = torch.cat([torch.arange(len(a), device=a.device), torch.nonzero(inx)[:, 0], torch.nonzero(iny)[:, 0]])
        col = torch.cat([gx, nx[inx], gx[iny]])
        row = torch.cat([gy, gy[inx], ny[iny]])
        a, boxes, classes, bi, gt, best = a[sel], boxes[sel], classes[sel], bi[sel], gt[sel], best[sel]
        cx, cy, bw, bh, gx, gy = cx[sel], cy[sel], bw[sel], bh[sel], col, row
        lo, hi = -0.5 + 1e-4, 1.5 - 1e-4  # what cell_offset reaches at xy_scale 2
    return Assigned(
        batch_index=bi, anchor=a, row=gy, col=gx,
        tx=(cx - gx).clamp(lo, hi), ty=(cy - gy).clamp(lo, hi),
        tw=torch.log(bw / anchors[a, 0]).clamp(-TW_CLAMP, TW_CLAMP),
        th=torch.log(bh / anchors[a, 1]).clamp(-TW_CLAMP, TW_CLAMP),
        classes=classes, wh_norm=torch.stack([bw / w, bh / h], 1), boxes=boxes, gt=gt, best=best)


def task_aligned(t: Assigned, raw: torch.Tensor, boxes: torch.Tensor, topk: int, box_bins: int = 0) -> torch.Tensor:
    """Which candidate rows of ``t`` (every anchor of a box's cells, ``build_targets(every_anchor=True)``)
    learn their box: the best by shape IoU, and per box the ``topk`` - 1 other rows of the highest
    alignment s * u^6 (TOOD's metric, alpha 1, beta 6), s the predicted confidence of the box's class
    (objectness x class probability) and u the IoU of the predicted box ``boxes`` (B, A, h, w, 4) with it.
    Returns a (M,) bool mask; the metric is computed without gradient."""
    with torch.no_grad():
        pred, k = raw[t.index], box_channels(box_bins)
        s = torch.sigmoid(pred[:, k]) * torch.softmax(pred[:, k + 1:], -1).gather(1, t.classes[:, None])[:, 0]
        u = paired_iou(boxes[t.index], t.boxes)
        metric = torch.where(t.best, torch.inf, s * u ** 6)  # the best by shape first in its box's ranking
        order = torch.argsort(metric, descending=True, stable=True)
        order = order[torch.argsort(t.gt[order], stable=True)]  # grouped by box, most aligned first
        g = t.gt[order]
        rank = torch.arange(len(g), device=g.device) - torch.searchsorted(g, g)
        keep = torch.zeros(len(g), dtype=torch.bool, device=g.device)
        keep[order] = rank < topk
        return keep | t.best


def _select(t: Assigned, keep: torch.Tensor) -> Assigned:
    return Assigned(*(v[keep] for v in t))


def dfl_targets(t: Assigned, stride: int, bins: int, xy_scale: float = 1.0) -> torch.Tensor:
    """(M, 4) the distances left, top, right, bottom (grid cells) from each responsible cell's centre to its
    box's sides plus ``model.dfl_offset``, in [0, bins - 1 - 0.01] (a side beyond the last bin: at it)."""
    cx, cy = t.col.to(t.boxes) + 0.5, t.row.to(t.boxes) + 0.5
    b = t.boxes / stride
    d = torch.stack([cx - b[:, 0], cy - b[:, 1], b[:, 2] - cx, b[:, 3] - cy], 1) + dfl_offset(xy_scale)
    return d.clamp(0, bins - 1 - 0.01)


def dfl(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The distribution focal loss (GFL's): logits (M, 4 n) of four sides' distributions over 0 .. n - 1,
    targets (M, 4) in [0, n - 1) -> (M,) the mean over the sides of the cross-entropy to the bin below
    the target weighted by its nearness plus that to the bin above weighted by its."""
    m, n = len(target), logits.shape[-1] // 4
    lo = target.floor().long()
    w_hi = target - lo
    lg = logits.reshape(m * 4, n)
    ce = lambda k: F.cross_entropy(lg, k.reshape(-1), reduction="none").view(m, 4)  # noqa: E731
    return ((1 - w_hi) * ce(lo) + w_hi * ce(lo + 1)).mean(1)


def region_loss(raw: torch.Tensor, targets: Targets, anchors: torch.Tensor, seen: int = 10**9,
                cfg: LossConfig = LossConfig(), stride: int = 32,
                xy_scale: float = 1.0, box_bins: int = 0) -> tuple[torch.Tensor, dict[str, float]]:
    """The loss of a batch (summed, divided by the batch size) and its terms as floats.

    raw: (B, A, h, w, k + 1 + C) from ``YOLO.forward``; targets in input pixels; ``xy_scale`` and
    ``box_bins`` the model's (``cfg.cells`` 3 needs xy_scale 2: a neighbour cell's centre offsets reach
    (-0.5, 1.5); ``box_bins`` > 0 needs ``cfg.box_loss`` "ciou").
    """
    if xy_scale < CELLS_XY_SCALE[cfg.cells]:
        raise ValueError(f"cells={cfg.cells} needs a model of xy_scale >= {CELLS_XY_SCALE[cfg.cells]:g} (its centre "
                         f"offsets reach the neighbour), got {xy_scale}")
    if box_bins and cfg.box_loss != "ciou":
        raise ValueError(f"box_bins={box_bins} needs box_loss 'ciou', got {cfg.box_loss!r}")
    B, A, h, w, _ = raw.shape
    k = box_channels(box_bins)
    device = raw.device
    anchors = anchors.to(device)
    if box_bins:  # every cell's box without its gradient (the responsible ones' are decoded again, below)
        with torch.no_grad():
            boxes = decode(raw.detach(), anchors, stride, xy_scale, box_bins)[0]
        obj = torch.sigmoid(raw[..., k])
    else:
        boxes, obj, _ = decode(raw, anchors, stride, xy_scale, box_bins)  # (B, N, 4), (B, N)
    obj = obj.view(B, A, h, w)
    # -- no-object mask: everything, less predictions overlapping any box (crowd included) by > ignore_iou
    noobj = torch.ones(B, A, h, w, dtype=torch.bool, device=device)
    with torch.no_grad():
        for b in range(B):
            gt = targets.boxes[targets.batch_index == b]
            if len(gt):
                best = box_iou(boxes[b], gt).max(1).values.view(A, h, w)
                noobj[b] &= best <= cfg.ignore_iou
    if cfg.assign == "task":
        t = build_targets(targets, anchors, (h, w), stride, cells=cfg.cells, every_anchor=True)
        t = _select(t, task_aligned(t, raw, boxes.view(B, A, h, w, 4), cfg.task_topk, box_bins))
    else:
        t = build_targets(targets, anchors, (h, w), stride, cfg.positive_iou, cfg.cells)
    noobj[t.index] = False
    terms = {}
    pred = raw[t.index]  # (M, k + 1 + C)
    # the responsible predictions' decoded boxes, with their gradient
    pb = dfl_boxes(pred[:, :k], t.col, t.row, stride, xy_scale) if box_bins else boxes.view(B, A, h, w, 4)[t.index]
    scale = cfg.coord_scale * (2.0 - t.wh_norm[:, 0] * t.wh_norm[:, 1])
    if cfg.box_loss == "ciou":
        coord = (scale * complete_box_iou_loss(pb, t.boxes, reduction="none")).sum() if len(pb) else raw.sum() * 0
        if box_bins and len(pb):
            coord = coord + cfg.dfl_scale * (scale * dfl(pred[:, :k], dfl_targets(t, stride, box_bins, xy_scale))).sum()
    else:
        coord = (scale * ((cell_offset(pred[:, 0], xy_scale) - t.tx) ** 2 + (cell_offset(pred[:, 1], xy_scale) - t.ty) ** 2
                          + (pred[:, 2] - t.tw) ** 2 + (pred[:, 3] - t.th) ** 2)).sum()
    with torch.no_grad():
        iou = paired_iou(pb.detach(), t.boxes)
    if cfg.obj_loss in ("bce", "qfl"):
        logit, y = raw[..., k], iou.clamp(0, 1)
        pos = F.binary_cross_entropy_with_logits(logit[t.index], y, reduction="none")
        neg = F.binary_cross_entropy_with_logits(logit[noobj], torch.zeros_like(logit[noobj]), reduction="none")
        if cfg.obj_loss == "qfl":  # the focal weight |y - p|^2 (the targets detached, p with its gradient: GFL's)
            pos, neg = pos * (obj[t.index] - y) ** 2, neg * obj[noobj] ** 2
        objl, noobjl = cfg.object_scale * pos.sum(), cfg.noobject_scale * neg.sum()
    else:
        objl = cfg.object_scale * ((obj[t.index] - iou) ** 2).sum()
        noobjl = cfg.noobject_scale * (obj[noobj] ** 2).sum()
    clsl = cfg.class_scale * F.cross_entropy(pred[:, k + 1:], t.classes, reduction="sum") if len(pred) else raw.sum() * 0
    loss = coord + objl + noobjl + clsl
    if seen < cfg.warmup_images and not box_bins:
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
