"""COCO detection data for training and evaluation: letterbox, augmentation, batching.

Reads any COCO detection file (berrydata's first: ``DIR`` with ``annotations/instances_{split}.json``
and ``images/{split}``). Categories are numbered 0..C-1 in the order of their ids. Boxes are
``(M, 4) xyxy`` in letterboxed input pixels; ``iscrowd`` boxes come as ignore regions. ``unletterbox``
maps boxes back to the original image (for detections).

Augmentation (train): HSV jitter (darknet's hue 0.1, saturation and exposure 1.5), horizontal flip,
random scale (0.75-1.25) and translation (10 %); with ``Augment.mosaic`` > 0, that share of the
training images are mosaics (YOLOv4's, a departure from YOLOv2): four letterboxed images, each cropped
to one quadrant around a random joint, at their native scale. Randomness of item i in epoch e comes from
``SeedSequence([seed, e, i])``: the same whatever the number of DataLoader workers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from .errors import DetError

__all__ = ["Augment", "CocoDetection", "collate", "resolve_split", "letterbox", "unletterbox"]


def resolve_split(data: str | Path, split: str, images: str | Path | None = None) -> tuple[Path, Path]:
    """(annotation file, image folder) of a split: a berrydata dataset folder, or a COCO JSON + ``images``."""
    data = Path(data)
    if data.is_dir():
        ann = data / "annotations" / f"instances_{split}.json"
        root = Path(images) if images else data / "images" / split
    elif data.is_file():
        ann, root = data, Path(images) if images else data.parent
    else:
        raise DetError(f"no dataset at {data}")
    if not ann.is_file():
        raise DetError(f"{data} has no split {split!r} ({ann} is missing)")
    if not root.is_dir():
        raise DetError(f"image folder {root} is missing")
    return ann, root


def letterbox(img: np.ndarray, size: int, fill: int = 114) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Resize keeping the aspect ratio and pad to size x size: image, scale, (pad_x, pad_y) pixels."""
    h, w = img.shape[:2]
    s = size / max(h, w)
    nh, nw = max(1, round(h * s)), max(1, round(w * s))
    if (nh, nw) == (h, w) == (size, size):  # already the size (a resize to the same size is the identity)
        return np.ascontiguousarray(img), 1.0, (0, 0)
    out = np.full((size, size, 3), fill, np.uint8)
    py, px = (size - nh) // 2, (size - nw) // 2
    out[py:py + nh, px:px + nw] = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR if s < 1 else cv2.INTER_CUBIC)
    return out, s, (px, py)


def unletterbox(boxes: torch.Tensor, scale: float, pad: tuple[float, float]) -> torch.Tensor:
    """xyxy boxes (K, 4) in letterboxed input pixels -> original image pixels (a new tensor): the inverse
    of ``letterbox``'s ``scale`` and ``pad``."""
    px, py = pad
    b = boxes.clone()
    b[:, [0, 2]] = (b[:, [0, 2]] - px) / scale
    b[:, [1, 3]] = (b[:, [1, 3]] - py) / scale
    return b


@dataclass(frozen=True)
class Augment:
    hue: float = 0.1  # fraction of the hue circle (darknet hue = .1)
    saturation: float = 1.5  # multiplier range [1/x, x] (darknet saturation = 1.5)
    exposure: float = 1.5  # multiplier range [1/x, x] (darknet exposure = 1.5)
    flip: float = 0.5  # probability of a horizontal flip
    scale: tuple[float, float] = (0.75, 1.25)
    translate: float = 0.1  # fraction of the image size
    min_visible: float = 0.3  # a box cut to less than this share of its area by the frame is dropped
    mosaic: float = 0.0  # probability of a 4-image mosaic (0: none, YOLOv2's)


class CocoDetection(torch.utils.data.Dataset):
    """Images (3, S, S) float in [0, 1] with targets {boxes, classes, crowd, image_id, scale, pad}."""

    def __init__(self, ann_file: str | Path, image_root: str | Path, img_size: int = 416,
                 augment: Augment | None = None, seed: int = 0):
        try:
            doc = json.loads(Path(ann_file).read_text(encoding="utf-8"))
            cats = sorted(doc["categories"], key=lambda c: c["id"])
            images = doc["images"]
            anns = doc["annotations"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise DetError(f"{ann_file} is not a COCO detection file: {e}") from None
        self.ann_file, self.root = Path(ann_file), Path(image_root)
        self.img_size, self.augment, self.seed, self.epoch = int(img_size), augment, int(seed), 0
        self.category_ids = [int(c["id"]) for c in cats]
        self.class_names = [str(c["name"]) for c in cats]
        index = {cid: k for k, cid in enumerate(self.category_ids)}
        self.images = images
        self.targets: list[np.ndarray] = []  # per image (M, 6): x1 y1 x2 y2 class crowd, original pixels
        by_image: dict[int, list] = {}
        for a in anns:
            if a.get("category_id") not in index:
                continue
            x, y, w, h = a["bbox"]
            if w <= 0 or h <= 0:
                continue
            by_image.setdefault(a["image_id"], []).append([x, y, x + w, y + h, index[a["category_id"]],
                                                           1.0 if a.get("iscrowd", 0) else 0.0])
        for img in images:
            self.targets.append(np.asarray(by_image.get(img["id"], []), np.float32).reshape(-1, 6))

    def __len__(self) -> int:
        return len(self.images)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def load_image(self, i: int) -> np.ndarray:
        path = self.root / self.images[i]["file_name"]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
        if bgr is None:
            raise DetError(f"cannot read image {path}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def box_sizes(self) -> np.ndarray:
        """(N, 2) letterboxed pixel sizes of every non-crowd box (for anchors)."""
        out = []
        for img, t in zip(self.images, self.targets):
            s = self.img_size / max(img["width"], img["height"])
            t = t[t[:, 5] == 0]
            out.append(np.stack([(t[:, 2] - t[:, 0]) * s, (t[:, 3] - t[:, 1]) * s], 1))
        return np.concatenate(out) if out else np.zeros((0, 2))

    def _letterboxed(self, i: int):
        img = self.load_image(i)
        t = self.targets[i].copy()
        img, s, (px, py) = letterbox(img, self.img_size)
        t[:, [0, 2]] = t[:, [0, 2]] * s + px
        t[:, [1, 3]] = t[:, [1, 3]] * s + py
        return img, t, s, (px, py)

    def _mosaic(self, i: int, rng: np.random.Generator):
        """Image i and three random others, each cropped (at a random offset) to one quadrant of the frame
        around a random joint in its middle half; boxes clipped to their quadrant."""
        S = self.img_size
        xc, yc = (int(v) for v in rng.uniform(0.25 * S, 0.75 * S, 2))
        out, ts = np.full((S, S, 3), 114, np.uint8), []
        for (x0, y0, x1, y1), j in zip(((0, 0, xc, yc), (xc, 0, S, yc), (0, yc, xc, S), (xc, yc, S, S)),
                                       [i, *rng.integers(0, len(self), 3)]):
            img, t, *_ = self._letterboxed(int(j))
            w, h = x1 - x0, y1 - y0
            ox, oy = int(rng.integers(0, S - w + 1)), int(rng.integers(0, S - h + 1))
            out[y0:y1, x0:x1] = img[oy:oy + h, ox:ox + w]
            if len(t):
                nb = t[:, :4] + np.array([x0 - ox, y0 - oy] * 2, np.float32)
                ts.append(_clip_targets(nb, t, (x0, y0, x1, y1), self.augment.min_visible))
        return out, np.concatenate(ts).astype(np.float32) if ts else np.zeros((0, 6), np.float32)

    def __getitem__(self, i: int):
        """Image i (or, training with mosaics, a mosaic around it: then ``scale`` 1 and ``pad`` (0, 0))."""
        rng = None if self.augment is None else np.random.default_rng(np.random.SeedSequence([self.seed, self.epoch, i]))
        if rng is not None and self.augment.mosaic > 0 and rng.random() < self.augment.mosaic:
            (img, t), s, (px, py) = self._mosaic(i, rng), 1.0, (0, 0)
        else:
            img, t, s, (px, py) = self._letterboxed(i)
        if rng is not None:
            img, t = _augment(img, t, self.augment, rng)
        x = torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1).float().div_(255.0)
        return x, {"boxes": torch.from_numpy(t[:, :4].copy()), "classes": torch.from_numpy(t[:, 4].astype(np.int64)),
                   "crowd": torch.from_numpy(t[:, 5] > 0), "image_id": int(self.images[i]["id"]),
                   "scale": s, "pad": (px, py)}


def _clip_targets(boxes: np.ndarray, t: np.ndarray, frame: tuple, min_visible: float) -> np.ndarray:
    """Targets ``t`` (M, 6) with their moved ``boxes`` (M, 4) clipped to ``frame`` (x0, y0, x1, y1): those
    left with at least ``min_visible`` of their area and more than 1 px a side."""
    x0, y0, x1, y1 = frame
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    nb = np.clip(boxes, [x0, y0, x0, y0], [x1, y1, x1, y1])
    cw, ch = nb[:, 2] - nb[:, 0], nb[:, 3] - nb[:, 1]
    kept = (cw * ch >= min_visible * np.maximum(area, 1e-9)) & (cw > 1) & (ch > 1)
    return np.concatenate([nb, t[:, 4:]], 1)[kept]


def _augment(img: np.ndarray, t: np.ndarray, aug: Augment, rng: np.random.Generator):
    S = img.shape[0]
    # geometry: scale about the centre, translate, flip
    sc = rng.uniform(*aug.scale)
    tx, ty = rng.uniform(-aug.translate, aug.translate, 2) * S
    flip = rng.random() < aug.flip
    M = np.array([[sc, 0, (1 - sc) * S / 2 + tx], [0, sc, (1 - sc) * S / 2 + ty]], np.float32)
    if flip:
        M[0] = [-sc, 0, S - ((1 - sc) * S / 2 + tx)]
    img = cv2.warpAffine(img, M, (S, S), flags=cv2.INTER_LINEAR, borderValue=(114, 114, 114))
    if len(t):
        xs = t[:, [0, 2]] * M[0, 0] + M[0, 2]
        ys = t[:, [1, 3]] * M[1, 1] + M[1, 2]
        nb = np.stack([xs.min(1), ys.min(1), xs.max(1), ys.max(1)], 1)
        t = _clip_targets(nb, t, (0, 0, S, S), aug.min_visible)
    # colour: HSV jitter, as lookup tables on the 8-bit channels: the float formula's values at every
    # possible input, truncated as the float image's conversion to uint8 would be (the same image, 6x faster)
    hue = rng.uniform(-aug.hue, aug.hue) * 180.0
    gains = [np.exp(rng.uniform(-np.log(r), np.log(r))) for r in (aug.saturation, aug.exposure)]
    levels = np.arange(256, dtype=np.float32)
    luts = [((levels + np.float32(hue)) % np.float32(180.0)).astype(np.uint8)]
    luts += [np.clip(levels * np.float32(f), 0, 255).astype(np.uint8) for f in gains]
    h, s, v = cv2.split(cv2.cvtColor(img, cv2.COLOR_RGB2HSV))
    hsv = cv2.merge([cv2.LUT(c, lut) for c, lut in zip((h, s, v), luts)])
    img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return img, t.astype(np.float32)


def collate(batch):
    """Stack images; concatenate targets with the index of their image in the batch."""
    from .loss import Targets

    xs, ts = zip(*batch)
    boxes = torch.cat([t["boxes"] for t in ts]) if ts else torch.zeros(0, 4)
    return torch.stack(xs), Targets(
        boxes=boxes.reshape(-1, 4),
        classes=torch.cat([t["classes"] for t in ts]),
        batch_index=torch.cat([torch.full((len(t["boxes"]),), k, dtype=torch.int64) for k, t in enumerate(ts)]),
        crowd=torch.cat([t["crowd"] for t in ts]),
    ), list(ts)
