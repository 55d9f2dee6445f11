"""Settings without torch: the training configuration and the names it chooses among.

``berrydet.cli`` takes its option defaults and choices from here, so each setting has one default and
``berrydet --help`` does not import torch. ``berrydet.train`` re-exports ``TrainConfig``.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields

from .errors import DetError

__all__ = ["TrainConfig", "MODEL_NAMES", "OPTIMIZERS", "ANCHOR_SOURCES", "BOX_LOSSES", "NUM_ANCHORS", "default_of"]

MODEL_NAMES = ("yolov2-tiny", "yolov2", "yolov2-tiny-s16")  # ``berrydet.model.MODELS`` maps these to their backbones
OPTIMIZERS = ("adamw", "sgd")
ANCHOR_SOURCES = ("kmeans", "voc")
BOX_LOSSES = ("mse", "ciou")  # "mse": YOLOv2's; "ciou": 1 - complete IoU of the decoded box (departure)
NUM_ANCHORS = 5  # YOLOv2's: k of the k-means, and the length of the VOC anchors


@dataclass(frozen=True)
class TrainConfig:
    data: str
    out: str
    model: str = "yolov2-tiny"  # the original's model
    width: float = 1.0  # channel multiplier
    img: int = 416  # input size (the original: 416)
    epochs: int = 30
    batch: int = 16
    lr: float = 1e-3  # darknet's 0.001
    optimizer: str = "adamw"  # departure: AdamW converges in a CPU budget; "sgd" is darknet's (momentum 0.9)
    weight_decay: float = 5e-4  # darknet's decay
    warmup_epochs: float = 1.0  # linear warm-up (darknet: burn_in), then cosine to 5 % (departure: darknet steps)
    anchors: str = "kmeans"  # "kmeans" on the training boxes, or "voc" (the original's unfitted anchors)
    augment: bool = True
    multiscale: bool = False  # per batch, a size in [img - 96, img + 96] step 32 (YOLOv2's multi-scale)
    # -- departures from YOLOv2's recipe, each off by default (docs/detector.md, "Training recipe")
    mosaic: float = 0.0  # probability that a training image is a mosaic of 4 (YOLOv4's), at native scale
    ema: float = 0.0  # decay of an exponential moving average of the weights (0: none); validated and saved
    positive_iou: float = 0.0  # besides the best, the anchors of shape IoU >= this with a box learn it (0: none)
    box_loss: str = "mse"  # "mse" on tx ty tw th (YOLOv2's) or "ciou" on the decoded box
    workers: int = 2
    seed: int = 0
    device: str | None = None  # default: CUDA when present
    val_split: str = "val"
    train_split: str = "train"
    resume: bool = False
    tensorboard: bool | None = None  # TensorBoard event files beside results.csv; None: when tensorboard is installed

    def __post_init__(self):
        if self.model not in MODEL_NAMES:
            raise DetError(f"--model must be one of {', '.join(MODEL_NAMES)}, got {self.model!r}")
        if self.img % 32 or not 64 <= self.img <= 1024:
            raise DetError(f"--img must be a multiple of 32 in [64, 1024], got {self.img}")
        if not (0 < self.width <= 4):
            raise DetError(f"--width must be in (0, 4], got {self.width}")
        if self.epochs < 1 or self.batch < 1 or self.workers < 0:
            raise DetError("--epochs and --batch must be >= 1 and --workers >= 0")
        if not (math.isfinite(self.lr) and 0 < self.lr <= 1.0):
            raise DetError(f"--lr must be in (0, 1], got {self.lr}")
        if self.optimizer not in OPTIMIZERS:
            raise DetError(f"--optimizer must be {' or '.join(map(repr, OPTIMIZERS))}, got {self.optimizer!r}")
        if not 0.0 <= self.mosaic <= 1.0:
            raise DetError(f"--mosaic must be a probability in [0, 1], got {self.mosaic}")
        if not 0.0 <= self.ema < 1.0:
            raise DetError(f"--ema must be a decay in [0, 1), got {self.ema}")
        if not 0.0 <= self.positive_iou <= 1.0:
            raise DetError(f"--positive-iou must be in [0, 1], got {self.positive_iou}")
        if self.box_loss not in BOX_LOSSES:
            raise DetError(f"--box-loss must be {' or '.join(map(repr, BOX_LOSSES))}, got {self.box_loss!r}")
        if self.anchors not in ANCHOR_SOURCES:
            raise DetError(f"--anchors must be {' or '.join(map(repr, ANCHOR_SOURCES))}, got {self.anchors!r}")


def default_of(cls, name: str):
    """The default of dataclass ``cls``'s field ``name`` (a KeyError names a field without one)."""
    for f in fields(cls):
        if f.name == name:
            if f.default is not MISSING:
                return f.default
            if f.default_factory is not MISSING:
                return f.default_factory()
            raise KeyError(f"{cls.__name__}.{name} has no default")
    raise KeyError(f"{cls.__name__} has no field {name!r}")
