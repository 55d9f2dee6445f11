"""Box overlap, one home: IoU (``torchvision.ops.box_iou``), IoU of centred shapes, intersection over area.

Boxes are ``(N, 4)`` xyxy. Each function takes torch tensors or numpy arrays (or lists) and answers in
kind: a tensor for a tensor (its dtype and device), a float64 numpy array otherwise. An empty side gives
an empty ``(N, M)`` answer.

* ``box_iou(a, b)`` (N, M): area of overlap / area of union.
* ``paired_iou(a, b)`` (N,): the IoU of a[i] with b[i] (torch tensors), ``box_iou(a, b).diagonal()``
  without the N x N matrix.
* ``shape_iou(wh, anchors)`` (N, K): the IoU of sizes ``(w, h)`` as boxes centred at the origin (YOLOv2's
  anchor matching and k-means distance), min(w) min(h) / (wa ha + wb hb - min(w) min(h)).
* ``box_ioa(a, regions)`` (N, M): area of overlap / area of ``a`` (how much of a box lies inside an ignore
  region), ``pycocotools.mask.iou`` with every region marked crowd, as COCOeval treats ``iscrowd``;
  0 for a box of no area.
"""

from __future__ import annotations

import numpy as np
import torch
from torchvision.ops import box_iou as _tv_box_iou

__all__ = ["box_iou", "paired_iou", "shape_iou", "box_ioa"]


def _f64(x, cols: int) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, np.float64).reshape(-1, cols))


def box_iou(a, b):
    """IoU of xyxy boxes a (N, 4) and b (M, 4): (N, M)."""
    if isinstance(a, torch.Tensor):
        return _tv_box_iou(a, torch.as_tensor(b).to(a))
    return _tv_box_iou(_f64(a, 4), _f64(b, 4)).numpy()


def paired_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """IoU of box a[i] with b[i], both (N, 4) xyxy tensors: (N,), in torchvision's arithmetic."""
    lt, rb = torch.maximum(a[:, :2], b[:, :2]), torch.minimum(a[:, 2:], b[:, 2:])
    wh = (rb - lt).clamp(min=0)
    inter = wh[:, 0] * wh[:, 1]
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])  # noqa: E731
    return inter / (area(a) + area(b) - inter)


def _centred(wh: torch.Tensor) -> torch.Tensor:
    return torch.cat([-wh / 2, wh / 2], 1)


def shape_iou(wh, anchors):
    """IoU of sizes wh (N, 2) and anchors (K, 2) as boxes centred at the origin: (N, K)."""
    if isinstance(wh, torch.Tensor):
        return _tv_box_iou(_centred(wh), _centred(torch.as_tensor(anchors).to(wh)))
    return _tv_box_iou(_centred(_f64(wh, 2)), _centred(_f64(anchors, 2))).numpy()


def box_ioa(a, regions):
    """Share of each xyxy box a (N, 4) covered by each xyxy region (M, 4): (N, M)."""
    from pycocotools import mask as mask_utils

    t = a if isinstance(a, torch.Tensor) else None
    a = np.asarray(a.detach().cpu() if t is not None else a, np.float64).reshape(-1, 4)
    r = np.asarray(regions.detach().cpu() if isinstance(regions, torch.Tensor) else regions, np.float64).reshape(-1, 4)
    out = np.zeros((len(a), len(r)))
    if len(a) and len(r):
        xywh = lambda x: np.concatenate([x[:, :2], x[:, 2:] - x[:, :2]], 1)  # noqa: E731
        out = np.asarray(mask_utils.iou(xywh(a), xywh(r), [1] * len(r)), np.float64).reshape(len(a), len(r))
    return out if t is None else torch.as_tensor(out).to(t)
