"""Settings without torch: the training configuration, its named configurations, and the names they
choose among.

``TrainConfig`` is the one source of ``berrydet train``'s defaults, help text and ranges: the command's
options are generated from its fields (``berrydata.options``), ``args.json`` is its ``asdict`` and a
resumed run is compared with it. Its defaults are the best configuration measured, ``CONFIGS["berry"]``
(docs/experiments/2026-12-16-detector-ablation.md); ``CONFIGS["yolov2"]`` is the paper's YOLOv2 with
every departure off. ``TrainConfig.named(name, **fields)`` builds one; ``berrydet train --config NAME``
does, and flags override single fields. ``berrydet.train`` re-exports ``TrainConfig``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from berrydata.options import check_settings, default_of, setting

from .errors import DetError

__all__ = ["TrainConfig", "CONFIGS", "DEFAULT_CONFIG", "MODEL_NAMES", "OPTIMIZERS", "ANCHOR_SOURCES", "BOX_LOSSES",
           "OBJ_LOSSES", "HEADS", "ASSIGNERS", "CELLS", "CELLS_XY_SCALE", "cells_of", "NUM_ANCHORS", "PRECISIONS", "default_of",
           "COMPARED_ON_RESUME"]

MODEL_NAMES = ("yolov2-tiny", "yolov2", "yolov2-tiny-s16", "yolov2-tiny-s8")  # ``berrydet.model.MODELS`` maps these to their backbones
OPTIMIZERS = ("adamw", "sgd")
ANCHOR_SOURCES = ("kmeans", "voc")
HEADS = ("coupled", "decoupled")  # ``berrydet.model.HEADS``: YOLOv2's one 1x1 conv, or a box and a class branch
ASSIGNERS = ("shape", "task")  # which anchors learn a box (``berrydet.loss.build_targets``, ``task_aligned``)
PRECISIONS = ("auto", "fp32", "bf16", "fp16")  # berrydet.device.autocast_dtype resolves "auto"
BOX_LOSSES = ("mse", "ciou")  # "mse": YOLOv2's; "ciou": 1 - complete IoU of the decoded box (departure)
# "mse": YOLOv2's on sigmoid(to); "bce": binary cross-entropy to the same targets; "qfl": quality focal loss, the
# cross-entropy weighted by |target - sigmoid(to)|^2 (Li et al. 2020, GFL) (departures)
OBJ_LOSSES = ("mse", "bce", "qfl")
# cells that learn a box: its centre's (YOLOv2's), or also the two nearest neighbours (YOLOv5's), and the
# model's ``xy_scale`` each needs (how far beyond its cell a prediction's centre reaches: ``model.cell_offset``)
CELLS_XY_SCALE = {1: 1.0, 3: 2.0}
CELLS = tuple(CELLS_XY_SCALE)


def cells_of(xy_scale: float) -> int:
    """The ``--cells`` a model of this ``xy_scale`` (a checkpoint's; absent: 1) was trained with."""
    return next(c for c, x in CELLS_XY_SCALE.items() if x == float(xy_scale))
NUM_ANCHORS = 5  # YOLOv2's: k of the k-means, and the length of the VOC anchors
DEFAULT_CONFIG = "berry"

# The named configurations: each a set of fields that differ from TrainConfig's defaults (which are
# "berry"'s). A later measured improvement changes TrainConfig's defaults, and "yolov2" keeps the paper's.
CONFIGS: dict[str, dict] = {
    # the best measured on the paper recipe's dataset: a stride-8 tiny YOLOv2 at width 0.5 with a decoupled head
    # (+0.024 and +0.021 validation AP at 2 epochs on two seeds, docs/experiments/2026-12-18-box-departures.md)
    # and the three departures that each helped (CIoU +0.031 AP, several positives +0.008, EMA +0.008), 12
    # epochs in bf16
    "berry": {},
    # the default before it, 2026-12-18: the coupled head (docs/experiments/2026-12-18-box-quality.md: test
    # AP 0.684, AP75 0.820 in 43.8 min)
    "berry-s8": {"head": "coupled"},
    # the default before that, 2026-12-16 to 2026-12-18 (in fp32 then: add --precision fp32 to rerun a record
    # of those days exactly): stride 16, 6 epochs, 41 min on 2 cores, test AP 0.629, AP75 0.731
    # (docs/experiments/2026-12-16-detector-ablation.md)
    "berry-s16": {"model": "yolov2-tiny-s16", "epochs": 6, "head": "coupled"},
    # the paper's detector settings (tiny YOLOv2 at 416 px, YOLOv2's loss and assignment), every departure off
    "yolov2": {"model": "yolov2-tiny", "width": 1.0, "epochs": 30, "mosaic": 0.0, "ema": 0.0, "positive_iou": 0.0,
               "box_loss": "mse", "obj_loss": "mse", "cells": 1, "head": "coupled", "assign": "shape", "close_mosaic": 0,
               "box_bins": 0},
}


@dataclass(frozen=True)
class TrainConfig:
    data: str = setting(cli=False)
    out: str = setting(cli=False)
    config: str = setting(DEFAULT_CONFIG, "Named configuration the other fields start from: berry (the best "
                          "measured), berry-s8 and berry-s16 (the defaults before it) or yolov2 (the paper's, every "
                          "departure off); flags override single fields.",
                          choices=tuple(CONFIGS))
    model: str = setting("yolov2-tiny-s8", "Model: tiny YOLOv2 (the original's), its stride-16 or stride-8 variant, or YOLOv2.",
                         choices=MODEL_NAMES)
    width: float = setting(0.5, "Channel width multiplier.", min=0, max=4, min_open=True)
    head: str = setting("decoupled", "Head: coupled, YOLOv2's one 1x1 conv for boxes, objectness and classes; or "
                        "decoupled, a 3x3 box branch and a 3x3 class branch (YOLOX's).", choices=HEADS)
    img: int = setting(416, "Input size, a multiple of 32 (the original: 416).", min=64, max=1024)
    epochs: int = setting(12, "Training epochs.", min=1)
    batch: int = setting(16, "Global batch size.", min=1)
    lr: float = setting(1e-3, "Learning rate (darknet's 0.001).", min=0, max=1, min_open=True)
    optimizer: str = setting("adamw", "adamw (converges in a CPU budget) or sgd (darknet's, momentum 0.9).",
                             choices=OPTIMIZERS)
    weight_decay: float = setting(5e-4, "Weight decay (darknet's).", min=0)
    warmup_epochs: float = setting(1.0, "Linear learning-rate warm-up, in epochs, before the cosine decay to 5 %.",
                                   min=0)
    anchors: str = setting("kmeans", "kmeans on the training boxes, or voc (the original's unfitted anchors).",
                           choices=ANCHOR_SOURCES)
    augment: bool = setting(True, "HSV/flip/scale/translate augmentation.")
    multiscale: bool = setting(False, "A random input size per batch (img +- 96 px, YOLOv2's multi-scale).")
    # -- departures from YOLOv2's recipe (docs/detector.md, "Training recipe"); "yolov2" turns each off
    mosaic: float = setting(0.0, "Share of training images that are 4-image mosaics (YOLOv4's; measured -0.029 AP).",
                            min=0, max=1)
    close_mosaic: int = setting(0, "With --mosaic: no mosaics in the last N epochs (YOLOv8's close_mosaic; 0: mosaics "
                                "in every epoch).", min=0)
    scale_jitter: float = setting(0.25, "Each training image rescaled about its centre by U(1 - j, 1 + j) (YOLOv2's "
                                  "jitter, 0.25; 0: no rescale).", min=0, max=0.9)
    close_scale: int = setting(0, "No rescale in the last N epochs (as --close-mosaic; 0: --scale-jitter in every "
                               "epoch).", min=0)
    ema: float = setting(0.999, "Decay of an exponential moving average of the weights, validated and saved "
                         "(0: none).", min=0, max=1, max_open=True)
    positive_iou: float = setting(0.35, "Anchors of shape IoU >= this with a box learn it besides the best one "
                                  "(0: the best only, YOLOv2's).", min=0, max=1)
    assign: str = setting("shape", "Which anchors of a box's cell learn it: shape, the best anchor by shape IoU and "
                          "those reaching --positive-iou; task, the best by shape and the two others of highest "
                          "alignment (predicted class confidence x IoU^6 of the predicted box, TOOD's metric).",
                          choices=ASSIGNERS)
    box_loss: str = setting("ciou", "mse: YOLOv2's on tx ty tw th; ciou: 1 - complete IoU of the decoded box.",
                            choices=BOX_LOSSES)
    box_bins: int = setting(0, "Each side of a box a distribution over this many distances (grid cells from the "
                            "cell's centre), learnt with the distribution focal loss beside --box-loss ciou (GFL's, "
                            "YOLOv8's reg_max 16); 0: YOLOv2's tx ty tw th.", min=0, max=64)
    obj_loss: str = setting("mse", "Objectness loss to its targets (the IoU of a responsible prediction, 0 elsewhere): "
                            "mse, YOLOv2's on sigmoid(to); bce, binary cross-entropy on its logit; qfl, the quality focal loss "
                            "(that cross-entropy times |target - sigmoid(to)|^2, GFL's).",
                            choices=OBJ_LOSSES)
    cells: int = setting(1, "Cells that learn a box: 1, the cell of its centre (YOLOv2's); 3, also the horizontal and "
                         "vertical neighbours nearest the centre, with centre offsets 2 sigmoid - 0.5 that reach "
                         "them (YOLOv4's grid fix, YOLOv5's assignment).", choices=CELLS)
    init: str | None = setting(None, "Start from this checkpoint's weights (fine-tuning, e.g. on photographs after "
                               "rendered plants): the same model and width, its anchors kept, its head mapped to "
                               "DATA's classes by name.", shown="none: fresh weights")
    refit_anchors: bool = setting(False, "With --init: fit the anchors on DATA's boxes (--anchors) instead of "
                                  "keeping the checkpoint's.")
    workers: int = setting(2, "DataLoader workers.", min=0)
    seed: int = setting(0, "Seed of the weights, the anchors' k-means, the batches and the augmentation.")
    device: str | None = setting(None, "torch device.", shown="cuda when present, else cpu")
    precision: str = setting("auto", "Arithmetic of the forward pass (autocast; weights, loss and optimiser stay fp32): "
                             "auto is fp16 on CUDA, bf16 on a CPU with native bf16 (AMX or AVX512-BF16: 1.9x "
                             "the fp32 step), else fp32.", choices=PRECISIONS)
    val_split: str = setting("val", cli=False)
    train_split: str = setting("train", cli=False)
    resume: bool = setting(False, "Continue the run in --out from its last.pt.", cli=False)
    tensorboard: bool | None = setting(None, "TensorBoard event files in --out.", shown="when tensorboard is installed")

    def __post_init__(self):
        check_settings(self, DetError)
        if self.img % 32:
            raise DetError(f"--img must be a multiple of 32 in [64, 1024], got {self.img}")
        if self.box_bins == 1:
            raise DetError("--box-bins must be 0 (YOLOv2's tx ty tw th) or at least 2, got 1")
        if self.box_bins and self.box_loss != "ciou":
            raise DetError(f"--box-bins {self.box_bins} needs --box-loss ciou (a distribution has no tx ty tw th "
                           f"for {self.box_loss})")
        if self.refit_anchors and not self.init:
            raise DetError("--refit-anchors needs --init CKPT")

    @classmethod
    def named(cls, name: str = DEFAULT_CONFIG, **fields_) -> "TrainConfig":
        """Configuration ``name`` (``CONFIGS``) with ``fields_`` overriding single fields (None: not given)."""
        if name not in CONFIGS:
            raise DetError(f"--config must be one of {', '.join(CONFIGS)}, got {name!r}")
        given = {k: v for k, v in fields_.items() if v is not None}
        return cls(**{**CONFIGS[name], **given, "config": name})

    def differences(self, args: dict) -> dict:
        """The fields ``COMPARED_ON_RESUME`` whose value in a run's stored ``args`` (its ``args.json``)
        differs from this config's: {field: (there, here)}. A run written before the named configurations
        has no ``config``: it was trained with the defaults of then, ``CONFIGS["yolov2"]``; a field its args
        lack was added after it, a departure it did not have (``CONFIGS["yolov2"]``'s value)."""
        here = asdict(self)
        old = {**asdict(TrainConfig.named("yolov2", data=self.data, out=self.out)), **args} if "config" not in args \
            else {**here, **CONFIGS["yolov2"], **args}
        return {k: (old.get(k), here[k]) for k in COMPARED_ON_RESUME if old.get(k) != here[k]}


# what a resumed run must share with the run it continues (the rest: where it runs, its epochs, its data)
COMPARED_ON_RESUME = ("model", "width", "head", "assign", "img", "batch", "lr", "optimizer", "weight_decay", "warmup_epochs", "anchors",
                      "augment", "multiscale", "mosaic", "close_mosaic", "scale_jitter", "close_scale", "ema", "positive_iou", "box_loss", "obj_loss", "cells", "seed", "box_bins")
