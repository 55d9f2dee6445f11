"""Checkpoints: everything needed to rebuild a detector, loadable with ``weights_only=True``.

A checkpoint is a dict of plain values and tensors::

    format "berrydet-1", model, width, xy_scale (absent: 1), head (absent: "coupled"), box_bins (absent: 0), img_size, anchors (A, 2) grid cells, class_names,
    category_ids, state_dict, and for resuming: epoch, optimizer, best_map, history, seed, args
"""

from __future__ import annotations

from pathlib import Path

import torch

from berrydata.atomic import atomic_open

from .errors import DetError
from .model import YOLO

__all__ = ["FORMAT", "save_checkpoint", "load_checkpoint", "model_from_checkpoint", "init_weights", "head_of", "bins_of"]

FORMAT = "berrydet-1"
REQUIRED = ("model", "width", "img_size", "anchors", "class_names", "category_ids", "state_dict")


def save_checkpoint(path: str | Path, model: YOLO, img_size: int, class_names, category_ids, **extra) -> None:
    """Write atomically (``berrydata.atomic.atomic_open``: a unique temporary file, fsync, rename)."""
    ckpt = {"format": FORMAT, "model": model.name, "width": model.width, "xy_scale": model.xy_scale,
            "head": model.head_kind, "box_bins": model.box_bins, "img_size": int(img_size),
            "anchors": model.anchors.detach().cpu().tolist(), "class_names": list(class_names),
            "category_ids": [int(c) for c in category_ids],
            "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()}, **extra}
    with atomic_open(path) as f:
        torch.save(ckpt, f)


def load_checkpoint(path: str | Path) -> dict:
    """Read a checkpoint safely (``weights_only=True``); a foreign or corrupt file is a DetError."""
    path = Path(path)
    if not path.is_file():
        raise DetError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle errors, zip errors, truncated files, unsafe globals
        raise DetError(f"{path} is not a readable berrydet checkpoint ({type(e).__name__})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT or any(k not in ckpt for k in REQUIRED):
        raise DetError(f"{path} is not a berrydet checkpoint (format {FORMAT!r})")
    return ckpt


def head_of(ckpt: dict) -> str:
    """The head kind a checkpoint's model has (written before heads had kinds: YOLOv2's coupled one)."""
    return ckpt.get("head", "coupled")


def bins_of(ckpt: dict) -> int:
    """A checkpoint's ``box_bins`` (written before the distribution box target: 0, YOLOv2's tx ty tw th)."""
    return int(ckpt.get("box_bins", 0))


def model_from_checkpoint(ckpt: dict) -> YOLO:
    try:
        model = YOLO(ckpt["model"], len(ckpt["class_names"]), ckpt["anchors"], ckpt["width"], ckpt.get("xy_scale", 1.0),
                     head_of(ckpt), bins_of(ckpt))
        model.load_state_dict(ckpt["state_dict"])
    except (ValueError, RuntimeError, KeyError, TypeError) as e:
        raise DetError(f"checkpoint does not fit its model: {e}") from None
    return model


def init_weights(model: YOLO, ckpt: dict, class_names: list[str]) -> list[str]:
    """Fine-tuning's start: ``model``'s weights from checkpoint ``ckpt`` (the same model, width and number
    of anchors and head), its head mapped class by class by name: each anchor's box and objectness outputs
    come from the checkpoint, a class of ``class_names`` that the checkpoint has gets its class output, any
    other keeps the fresh head's. Returns the names kept."""
    src = {k: v for k, v in ckpt["state_dict"].items()}
    own = model.state_dict()
    a, c_src, c_dst = model.num_anchors, len(ckpt["class_names"]), model.num_classes
    if len(ckpt["anchors"]) != a:
        raise DetError(f"the checkpoint has {len(ckpt['anchors'])} anchors, the model {a}")
    kept = [n for n in class_names if n in ckpt["class_names"]]
    if head_of(ckpt) != model.head_kind:
        raise DetError(f"the checkpoint has a {head_of(ckpt)} head, the model a {model.head_kind} one")
    if bins_of(ckpt) != model.box_bins:
        raise DetError(f"the checkpoint has --box-bins {bins_of(ckpt)}, the model {model.box_bins}")
    # the outputs with per-anchor class channels, and how many box channels come before them in each anchor's
    n_box = model.box_ch + 1
    per_class = {"head.weight": n_box, "head.bias": n_box} if model.head_kind == "coupled" else \
        {"head.cls_out.weight": 0, "head.cls_out.bias": 0}
    for key, value in own.items():
        if key in per_class:
            n = per_class[key]
            w = src[key].reshape(a, n + c_src, *src[key].shape[1:])
            out = value.clone().reshape(a, n + c_dst, *value.shape[1:])
            out[:, :n] = w[:, :n]
            for k, name in enumerate(class_names):
                if name in ckpt["class_names"]:
                    out[:, n + k] = w[:, n + ckpt["class_names"].index(name)]
            own[key] = out.reshape(value.shape)
        elif key in src and src[key].shape == value.shape:
            own[key] = src[key]
        else:
            raise DetError(f"the checkpoint's {key} does not fit the model (another model or width?)")
    model.load_state_dict(own)
    return kept
