"""YOLOv2-family detectors: ``yolov2-tiny``, ``yolov2`` (Darknet-19 with the passthrough layer) and
``yolov2-tiny-s16`` (tiny with its output at stride 16), ``yolov2-tiny-s8`` (and one more step up, to
stride 8).

Output convention: the head gives ``(B, A * (5 + C), H/s, W/s)`` at the model's stride s (32, or 16
for ``-s16``); ``split_head`` views it as ``(B, A, H/s, W/s, 5 + C)`` with channels ``tx, ty, tw, th,
to, class logits...``. ``decode`` turns that into boxes ``(B, N, 4)`` xyxy in input pixels, objectness
``(B, N)`` and class probabilities ``(B, N, C)``, with N = A * H/s * W/s ordered (anchor, row, column):

* centre: (sigmoid(tx) + column) * stride, (sigmoid(ty) + row) * stride (with ``xy_scale`` s > 1, the
  model's: s * sigmoid(tx) - (s - 1) / 2 in place of sigmoid(tx), ``cell_offset``);
* size: anchor_w * exp(tw) * stride, anchor_h * exp(th) * stride (anchors in grid cells);
* confidence of class c = sigmoid(to) * softmax(logits)_c.

With ``box_bins`` n > 0 (departure, ``--box-bins``: the distribution box target of GFL, Li et al. 2020, as
YOLOv8's ``reg_max``) each anchor's four box channels are 4 n logits instead: for each side (left, top,
right, bottom) a distribution over the distances 0, 1, ..., n - 1 grid cells from the cell's centre,
less an offset ``xy_scale`` - 1/2 (every box whose centre lies where the cell's predictions reach is
representable), its expectation the distance (``dfl_distances``); the layout per anchor is then
``4 n box logits, to, class logits...`` (``box_channels``). The anchors still choose which predictions
learn a box; each distribution starts on the two bins around its anchor's half size (``YOLO._init_head``).

``postprocess`` keeps (box, class) pairs above a confidence and runs class-wise NMS
(``torchvision.ops.batched_nms``, IoU 0.4 as the original implementation).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.ops import batched_nms

from .config import HEADS, MODEL_NAMES

__all__ = ["MODELS", "VOC_ANCHORS", "YOLO", "build_model", "fused_for_inference", "split_head", "cell_offset", "decode", "scores", "postprocess",
           "postprocess_scores", "Detections", "box_channels", "dfl_offset", "dfl_distances", "dfl_boxes", "confidences"]

#: The VOC anchors (grid cells at stride 32) the original used unfitted; berrydet fits its own by k-means.
VOC_ANCHORS = ((1.08, 1.19), (3.42, 4.41), (6.63, 11.38), (9.42, 5.11), (16.62, 10.52))
TW_CLAMP = 8.0  # exp(8) = 2981 cells: no overflow at any learning rate


def _ch(c: int, width: float) -> int:
    return max(8, int(round(c * width / 8)) * 8)


class ConvBN(nn.Sequential):
    """Conv (no bias) + BatchNorm + LeakyReLU(0.1), as darknet."""

    def __init__(self, cin: int, cout: int, k: int = 3):
        super().__init__(nn.Conv2d(cin, cout, k, padding=k // 2, bias=False), nn.BatchNorm2d(cout),
                         nn.LeakyReLU(0.1, inplace=True))


def _space_to_depth(x: torch.Tensor, s: int = 2) -> torch.Tensor:
    """The passthrough 'reorg': (B, C, H, W) -> (B, C s^2, H/s, W/s)."""
    return F.pixel_unshuffle(x, s)


class TinyBackbone(nn.Module):
    """yolov2-tiny: six 3x3 convs with 2x2 max-pools (the last with stride 1), then two 3x3 convs."""

    stride = 32

    def __init__(self, width: float):
        super().__init__()
        c = [_ch(x, width) for x in (16, 32, 64, 128, 256, 512, 1024)]
        layers, cin = [], 3
        for i, cout in enumerate(c[:6]):
            layers.append(ConvBN(cin, cout))
            if i < 5:
                layers.append(nn.MaxPool2d(2, 2))
            else:
                layers += [nn.ZeroPad2d((0, 1, 0, 1)), nn.MaxPool2d(2, 1)]
            cin = cout
        layers += [ConvBN(cin, c[6]), ConvBN(c[6], c[6])]
        self.body = nn.Sequential(*layers)
        self.out_channels = c[6]
        self.stride16_channels = c[4]  # the fifth conv's output, before its pool: stride 16

    def forward(self, x):
        return self.body(x)


class TinyS16Backbone(TinyBackbone):
    """yolov2-tiny with its output at stride 16 (departure: YOLOv2 predicts at stride 32 only). The
    stride-32 features, reduced by a 1x1 conv and upsampled x2, are joined to the fifth conv's
    stride-16 features and fused by a 3x3 conv, as YOLOv3-tiny's second output does; a grid cell is
    then 16 px, so that berries of 5-15 px get cells and anchors of their own size."""

    stride = 16

    def __init__(self, width: float):
        super().__init__(width)
        c16, reduced = self.stride16_channels, _ch(128, width)
        self.reduce = ConvBN(self.out_channels, reduced, 1)
        self.fuse = ConvBN(reduced + c16, _ch(256, width))
        self.out_channels = _ch(256, width)

    def forward(self, x):
        f16 = self.body[:9](x)  # conv 1-5 and the four pools before it: stride 16
        f32 = self.body[9:](f16)
        up = F.interpolate(self.reduce(f32), scale_factor=2, mode="nearest")
        return self.fuse(torch.cat([up, f16], 1))


class Darknet19Backbone(nn.Module):
    """yolov2: Darknet-19 to stride 32, two 3x3 convs, and the passthrough from stride 16 (reorg)."""

    stride = 32

    def __init__(self, width: float):
        super().__init__()
        w = lambda c: _ch(c, width)  # noqa: E731
        self.stage16 = nn.Sequential(
            ConvBN(3, w(32)), nn.MaxPool2d(2, 2),
            ConvBN(w(32), w(64)), nn.MaxPool2d(2, 2),
            ConvBN(w(64), w(128)), ConvBN(w(128), w(64), 1), ConvBN(w(64), w(128)), nn.MaxPool2d(2, 2),
            ConvBN(w(128), w(256)), ConvBN(w(256), w(128), 1), ConvBN(w(128), w(256)), nn.MaxPool2d(2, 2),
            ConvBN(w(256), w(512)), ConvBN(w(512), w(256), 1), ConvBN(w(256), w(512)),
            ConvBN(w(512), w(256), 1), ConvBN(w(256), w(512)),
        )
        self.stage32 = nn.Sequential(
            nn.MaxPool2d(2, 2),
            ConvBN(w(512), w(1024)), ConvBN(w(1024), w(512), 1), ConvBN(w(512), w(1024)),
            ConvBN(w(1024), w(512), 1), ConvBN(w(512), w(1024)),
            ConvBN(w(1024), w(1024)), ConvBN(w(1024), w(1024)),
        )
        self.passthrough = ConvBN(w(512), w(64), 1)
        self.fuse = ConvBN(w(1024) + 4 * w(64), w(1024))
        self.out_channels = w(1024)

    def forward(self, x):
        f16 = self.stage16(x)
        f32 = self.stage32(f16)
        p = _space_to_depth(self.passthrough(f16))
        return self.fuse(torch.cat([p, f32], 1))


class TinyS8Backbone(TinyS16Backbone):
    """yolov2-tiny-s16 with one more step up to stride 8 (departure): its fused stride-16 features, reduced
    by a 1x1 conv and upsampled x2, joined to the fourth conv's stride-8 features and fused by a 3x3 conv
    (the top-down path of a feature pyramid, to its finest level only): 8 px cells for berries under 8 px."""

    stride = 8

    def __init__(self, width: float):
        super().__init__(width)
        c8, reduced = _ch(128, width), _ch(64, width)  # the fourth conv's channels: c[3] of TinyBackbone
        self.reduce8 = ConvBN(self.out_channels, reduced, 1)
        self.fuse8 = ConvBN(reduced + c8, _ch(128, width))
        self.out_channels = _ch(128, width)

    def forward(self, x):
        f8 = self.body[:7](x)  # conv 1-4 and the three pools before it: stride 8
        f16 = self.body[7:9](f8)
        f32 = self.body[9:](f16)
        p16 = self.fuse(torch.cat([F.interpolate(self.reduce(f32), scale_factor=2, mode="nearest"), f16], 1))
        return self.fuse8(torch.cat([F.interpolate(self.reduce8(p16), scale_factor=2, mode="nearest"), f8], 1))


MODELS = dict(zip(MODEL_NAMES, (TinyBackbone, Darknet19Backbone, TinyS16Backbone, TinyS8Backbone), strict=True))  # names: berrydet.config
INPUT_MULTIPLE = 32  # every backbone pools to stride 32: inputs are multiples of 32 whatever the output stride


def box_channels(bins: int = 0) -> int:
    """An anchor's box channels before its objectness: tx ty tw th (YOLOv2's, ``bins`` 0), or four
    distributions of ``bins`` logits each (``--box-bins``)."""
    return 4 * bins if bins else 4


def dfl_offset(xy_scale: float = 1.0) -> float:
    """How far (grid cells) a side's distance may fall below 0 with ``box_bins``: a box centred anywhere a
    cell's predictions reach (``cell_offset``: up to (xy_scale - 1) / 2 beyond the cell) may end before
    the cell's centre."""
    return float(xy_scale) - 0.5


def dfl_distances(logits: torch.Tensor, xy_scale: float = 1.0) -> torch.Tensor:
    """(..., 4 n) distribution logits -> (..., 4) distances left, top, right, bottom from the cell's
    centre in grid cells: the expectation of each side's softmax over 0 .. n - 1, less ``dfl_offset``."""
    n = logits.shape[-1] // 4
    p = torch.softmax(logits.reshape(*logits.shape[:-1], 4, n), -1)
    return p @ torch.arange(n, dtype=p.dtype, device=p.device) - dfl_offset(xy_scale)


def dfl_boxes(logits: torch.Tensor, col: torch.Tensor, row: torch.Tensor, stride: int = 32,
              xy_scale: float = 1.0) -> torch.Tensor:
    """(..., 4 n) distribution logits of the cells at (``col``, ``row``) (broadcast with them) -> (..., 4)
    boxes xyxy in input pixels: each side ``dfl_distances`` from the cell's centre."""
    d = dfl_distances(logits, xy_scale)
    cx, cy = col + 0.5, row + 0.5
    return torch.stack([cx - d[..., 0], cy - d[..., 1], cx + d[..., 2], cy + d[..., 3]], -1).mul(stride)


class DecoupledHead(nn.Module):
    """A decoupled head (departure; YOLOX's, Ge et al. 2021, one 3x3 conv a branch at this size): a box
    branch (3x3 conv, then 1x1 to each anchor's box channels and objectness) and a class branch (3x3 conv,
    then 1x1 to each anchor's class logits), instead of YOLOv2's one 1x1 conv for all of them. Gives the
    raw head that conv gives through ``split_head``: (B, A, h, w, k + 1 + C), each anchor's k box channels
    (``box_channels``) and objectness before its C classes, joined in one copy (each branch's output
    viewed cells-first, as a channels-last conv writes it: 0.73x the head's forward and backward time of
    joining them channels-first and then permuting, with 16 box bins, the same numbers)."""

    def __init__(self, cin: int, num_anchors: int, num_classes: int, box_bins: int = 0):
        super().__init__()
        # an anchor's box-branch outputs: its box channels and its objectness
        self.num_anchors, self.num_classes, self.box_obj_ch = num_anchors, num_classes, box_channels(box_bins) + 1
        self.box_branch, self.box_out = ConvBN(cin, cin), nn.Conv2d(cin, num_anchors * self.box_obj_ch, 1)
        self.cls_branch, self.cls_out = ConvBN(cin, cin), nn.Conv2d(cin, num_anchors * num_classes, 1)

    def outputs(self) -> tuple[nn.Conv2d, nn.Conv2d]:
        return self.box_out, self.cls_out

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        b, _, h, w = f.shape
        box = self.box_out(self.box_branch(f)).permute(0, 2, 3, 1).reshape(b, h, w, self.num_anchors, self.box_obj_ch)
        cls = self.cls_out(self.cls_branch(f)).permute(0, 2, 3, 1).reshape(b, h, w, self.num_anchors, self.num_classes)
        return torch.cat([box.permute(0, 3, 1, 2, 4), cls.permute(0, 3, 1, 2, 4)], -1).contiguous()


class YOLO(nn.Module):
    """A YOLOv2-family detector: backbone + 1x1 head of A * (5 + C) channels at the backbone's stride
    (``stride``: 32, 16 for ``yolov2-tiny-s16``, 8 for ``-s8``), or with ``head="decoupled"`` a
    ``DecoupledHead`` of the same layout; anchors in grid cells of that stride; ``xy_scale`` how far
    from its cell a prediction's centre reaches (``decode``); ``box_bins`` > 0: each side of a box a
    distribution of that many distances (A * (4 box_bins + 1 + C) channels, ``dfl_distances``)."""

    def __init__(self, name: str = "yolov2-tiny", num_classes: int = 2, anchors=VOC_ANCHORS, width: float = 1.0,
                 xy_scale: float = 1.0, head: str = "coupled", box_bins: int = 0):
        super().__init__()
        if head not in HEADS:
            raise ValueError(f"unknown head {head!r} (known: {', '.join(HEADS)})")
        self.head_kind = head
        if box_bins < 0 or box_bins == 1:
            raise ValueError(f"box_bins must be 0 (tx ty tw th) or at least 2, got {box_bins}")
        self.box_bins = int(box_bins)
        if xy_scale < 1:
            raise ValueError(f"xy_scale must be >= 1, got {xy_scale}")
        self.xy_scale = float(xy_scale)  # centre offsets xy_scale * sigmoid - (xy_scale - 1) / 2 (``decode``)
        if name not in MODELS:
            raise ValueError(f"unknown model {name!r} (known: {', '.join(MODELS)})")
        if not (0.0 < width <= 4.0):
            raise ValueError(f"width multiplier must be in (0, 4], got {width}")
        self.name, self.width, self.num_classes = name, float(width), int(num_classes)
        self.register_buffer("anchors", torch.as_tensor(anchors, dtype=torch.float32).reshape(-1, 2))
        self.backbone = MODELS[name](width)
        self.stride = int(self.backbone.stride)
        c = self.backbone.out_channels
        self.head = nn.Conv2d(c, self.num_anchors * (self.box_ch + 1 + self.num_classes), 1) if head == "coupled" \
            else DecoupledHead(c, self.num_anchors, self.num_classes, self.box_bins)
        self._init_head()

    @property
    def num_anchors(self) -> int:
        return int(self.anchors.shape[0])

    @property
    def box_ch(self) -> int:
        """An anchor's box channels, where its objectness channel is (``box_channels``)."""
        return box_channels(self.box_bins)

    def _init_head(self):
        outs = (self.head,) if self.head_kind == "coupled" else self.head.outputs()
        for conv in outs:
            nn.init.normal_(conv.weight, std=0.01)
            nn.init.zeros_(conv.bias)
        with torch.no_grad():  # start with objectness ~0.01 everywhere (a common prior, not darknet's)
            b = outs[0].bias.view(self.num_anchors, -1)
            b[:, self.box_ch] = -math.log(99.0)
            if self.box_bins:  # each side's distribution at its anchor's half size: DFL's two bins around it
                n = self.box_bins
                y = (self.anchors[:, [0, 1, 0, 1]] / 2 + dfl_offset(self.xy_scale)).clamp(0, n - 1 - 0.01)  # (A, 4)
                lo = y.floor()
                p = torch.full((*y.shape, n), 1e-4).scatter_(-1, lo.long()[..., None], (lo + 1 - y)[..., None])
                p.scatter_(-1, lo.long()[..., None] + 1, (y - lo)[..., None])
                b[:, :4 * n] = p.clamp(min=1e-4).log().reshape(self.num_anchors, -1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Images (B, 3, H, W) in [0, 1], H and W divisible by 32 -> raw head (B, A, H/s, W/s, k + 1 + C), k = ``box_ch``."""
        if x.shape[-1] % INPUT_MULTIPLE or x.shape[-2] % INPUT_MULTIPLE:
            raise ValueError(f"input size must be divisible by {INPUT_MULTIPLE}, got {tuple(x.shape[-2:])}")
        out = self.head(self.backbone(x))
        return split_head(out, self.num_anchors) if self.head_kind == "coupled" else out


def build_model(name: str, num_classes: int, anchors, width: float = 1.0, xy_scale: float = 1.0,
                head: str = "coupled", box_bins: int = 0) -> YOLO:
    return YOLO(name, num_classes, anchors, width, xy_scale, head, box_bins)


def fused_for_inference(model: nn.Module) -> nn.Module:
    """An inference copy of ``model`` (eval mode) with each ``ConvBN``'s BatchNorm folded into its conv
    (its running statistics and affine into the conv's weight and a bias: ``fuse_conv_bn_eval``), one
    pass over the activations less a layer; the same outputs to float rounding (~1e-6). ``model`` itself
    is left as it is. Only for inference: the copy's BatchNorms are gone."""
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    out = copy.deepcopy(model).eval()
    for m in out.modules():
        if isinstance(m, ConvBN) and isinstance(m[1], nn.BatchNorm2d):
            m[0], m[1] = fuse_conv_bn_eval(m[0], m[1]), nn.Identity()
    return out


def split_head(out: torch.Tensor, num_anchors: int) -> torch.Tensor:
    """(B, A (k + 1 + C), h, w) -> (B, A, h, w, k + 1 + C)."""
    b, ch, h, w = out.shape
    return out.view(b, num_anchors, ch // num_anchors, h, w).permute(0, 1, 3, 4, 2).contiguous()


def cell_offset(t: torch.Tensor, xy_scale: float = 1.0) -> torch.Tensor:
    """A centre's offset in its cell from the raw tx (or ty): sigmoid(t) in (0, 1) at ``xy_scale`` 1
    (YOLOv2's, which reaches a cell's edges only at infinite t), xy_scale * sigmoid(t) - (xy_scale - 1) / 2
    otherwise: at 2, (-0.5, 1.5), as YOLOv4's grid-sensitivity fix and YOLOv5, so that a cell can also
    predict a centre in the half of its neighbour next to it."""
    s = torch.sigmoid(t)
    return s if xy_scale == 1 else xy_scale * s - (xy_scale - 1) / 2


def decode(raw: torch.Tensor, anchors: torch.Tensor, stride: int = 32, xy_scale: float = 1.0, box_bins: int = 0):
    """Raw head (B, A, h, w, k + 1 + C) -> boxes (B, N, 4) xyxy pixels, objectness (B, N), class probs
    (B, N, C); k = ``box_channels(box_bins)``, the model's."""
    b, a, h, w, _ = raw.shape
    k = box_channels(box_bins)
    gy, gx = torch.meshgrid(torch.arange(h, device=raw.device), torch.arange(w, device=raw.device), indexing="ij")
    if box_bins:
        boxes = dfl_boxes(raw[..., :k], gx, gy, stride, xy_scale).view(b, -1, 4)
    else:
        cx = (cell_offset(raw[..., 0], xy_scale) + gx) * stride
        cy = (cell_offset(raw[..., 1], xy_scale) + gy) * stride
        aw = anchors[:, 0].view(1, a, 1, 1).to(raw)
        ah = anchors[:, 1].view(1, a, 1, 1).to(raw)
        bw = aw * torch.exp(raw[..., 2].clamp(-TW_CLAMP, TW_CLAMP)) * stride
        bh = ah * torch.exp(raw[..., 3].clamp(-TW_CLAMP, TW_CLAMP)) * stride
        boxes = torch.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], -1).view(b, -1, 4)
    return (boxes, *_obj_cls(raw, k))


def _obj_cls(raw: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Objectness (B, N) and class probabilities (B, N, C) of a raw head whose objectness is channel k."""
    obj = torch.sigmoid(raw[..., k]).view(raw.shape[0], -1)
    return obj, torch.softmax(raw[..., k + 1:], -1).view(raw.shape[0], obj.shape[1], -1)


def confidences(raw: torch.Tensor, box_bins: int = 0) -> torch.Tensor:
    """Raw head -> confidences (B, N, C) = objectness x class probability, the boxes left undecoded
    (what the reward oracle needs: ``scores``' second output, the same arithmetic)."""
    obj, cls = _obj_cls(raw, box_channels(box_bins))
    return obj.unsqueeze(-1) * cls


def scores(raw: torch.Tensor, anchors: torch.Tensor, stride: int = 32,
           xy_scale: float = 1.0, box_bins: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw head -> boxes (B, N, 4) xyxy pixels and confidences (B, N, C) = objectness x class probability."""
    boxes, obj, cls = decode(raw, anchors, stride, xy_scale, box_bins)
    return boxes, obj.unsqueeze(-1) * cls


@dataclass
class Detections:
    """One image's detections: boxes (K, 4) xyxy pixels, scores (K,), classes (K,) int64 (0-based)."""

    boxes: torch.Tensor
    scores: torch.Tensor
    classes: torch.Tensor


def postprocess(boxes: torch.Tensor, obj: torch.Tensor, cls: torch.Tensor, conf_thresh: float = 0.01,
                nms_iou: float = 0.4, max_det: int = 100) -> list[Detections]:
    """Per image: (box, class) pairs with obj * p_class >= conf_thresh, class-wise NMS, best max_det."""
    return postprocess_scores(boxes, obj.unsqueeze(-1) * cls, conf_thresh, nms_iou, max_det)


def postprocess_scores(boxes: torch.Tensor, conf: torch.Tensor, conf_thresh: float = 0.01, nms_iou: float = 0.4,
                       max_det: int = 100) -> list[Detections]:
    """``postprocess`` from the confidences (B, N, C) = objectness x class probability."""
    out = []
    for k in range(boxes.shape[0]):
        idx, c = torch.nonzero(conf[k] >= conf_thresh, as_tuple=True)
        bx, sc = boxes[k][idx], conf[k][idx, c]
        keep = batched_nms(bx, sc, c, nms_iou)[:max_det]
        out.append(Detections(bx[keep], sc[keep], c[keep]))
    return out
