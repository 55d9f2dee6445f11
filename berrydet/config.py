"""Settings without torch: the training configuration and the names it chooses among.

``berrydet.cli`` takes its option defaults and choices from here, so each setting has one default and
``berrydet --help`` does not import torch. ``berrydet.train`` re-exports ``TrainConfig``.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields

from .errors import DetError

__all__ = ["TrainConfig", "MODEL_NAMES", "OPTIMIZERS", "ANCHOR_SOURCES", "NUM_ANCHORS", "default_of"]

MODEL_NAMES = ("yolov2-tiny", "yolov2", "yolov2-tiny-s16")  # ``berrydet.model.MODELS`` maps these to their backbones
OPTIMIZERS = ("adamw", "sgd")
ANCHOR_SOURCES = ("kmeans", "voc")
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
