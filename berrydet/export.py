"""ONNX: a berrydet checkpoint exported for onnxruntime (``berrydet.detector.OnnxDetector`` runs it).

    berrydet export runs/x/best.pt --format onnx --out runs/x/best.onnx [--img 320] [--dynamic-batch]
    det = Detector.load("runs/x/best.onnx")      # onnxruntime; the same API as a checkpoint's detector

The graph takes letterboxed images ``images`` (B, 3, S, S) float32 in [0, 1] (``berrydet.data.letterbox``,
done in Python by ``Detector``) and gives three outputs, the decode inside the graph:

* ``raw`` (B, A, S/s, S/s, k + 1 + C): the head, as ``YOLO.forward`` gives it;
* ``boxes`` (B, N, 4): xyxy in input pixels, ``berrydet.model.decode``;
* ``scores`` (B, N, C): objectness x class probability.

Class-wise NMS stays outside the graph (``postprocess_scores``, torchvision's ``batched_nms``):
``max_confidence`` needs none, and ``detect`` applies it in Python exactly as for a checkpoint.

The input side S is fixed at export (a multiple of 32; the checkpoint's training size by default),
the batch is 1 or, with ``dynamic_batch``, any. Everything needed to use the file rides in its
metadata (``metadata_props["berrydet"]``, JSON: format, model, classes, COCO category ids, anchors,
input size): a file without it is not a berrydet export. Exporting needs ``onnx``, running
``onnxruntime``: ``pip install 'berry[onnx]'``.
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path

import torch
from torch import nn

from berrydata.atomic import atomic_write_bytes

from . import __version__
from .checkpoint import load_checkpoint, model_from_checkpoint
from .detector import OnnxDetector
from .errors import DetError
from .model import INPUT_MULTIPLE, scores
from .onnxfile import META_KEY, ONNX_FORMAT, OPSET, OUTPUTS, need, read_metadata

__all__ = ["ONNX_FORMAT", "OUTPUTS", "export_onnx", "read_metadata", "OnnxDetector"]


class _Graph(nn.Module):
    """The exported computation: the model and its decode."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, images):
        raw = self.model(images)
        return (raw, *scores(raw, self.model.anchors, self.model.stride, self.model.xy_scale, self.model.box_bins))


def export_onnx(ckpt: str | Path, out: str | Path, img_size: int | None = None, dynamic_batch: bool = False,
                opset: int = OPSET) -> dict:
    """Export checkpoint ``ckpt`` to ``out`` (written atomically); returns the file's metadata."""
    onnx = need("onnx")
    c = load_checkpoint(ckpt)
    model = model_from_checkpoint(c).eval()
    size = int(img_size or c["img_size"])
    if size < INPUT_MULTIPLE or size % INPUT_MULTIPLE:
        raise DetError(f"--img must be a positive multiple of {INPUT_MULTIPLE}, got {size}")
    meta = {"format": ONNX_FORMAT, "berrydet": __version__, "model": c["model"], "width": c["width"], "head": model.head_kind, "box_bins": model.box_bins,
            "img_size": size, "stride": model.stride, "anchors": c["anchors"], "class_names": c["class_names"],
            "category_ids": c["category_ids"], "dynamic_batch": bool(dynamic_batch), "outputs": list(OUTPUTS),
            "input": "images (B, 3, S, S) float32 RGB in [0, 1], letterboxed", "nms": "outside the graph"}
    example = torch.zeros(2 if dynamic_batch else 1, 3, size, size)
    axes = {n: {0: "batch"} for n in ("images", *OUTPUTS)} if dynamic_batch else None
    buf = io.BytesIO()
    with warnings.catch_warnings():  # the tracer's notes on shape checks and constant folding
        warnings.simplefilter("ignore")
        torch.onnx.export(_Graph(model), (example,), buf, input_names=["images"], output_names=list(OUTPUTS),
                          dynamic_axes=axes, opset_version=opset, do_constant_folding=True, dynamo=False)
    proto = onnx.load_from_string(buf.getvalue())
    entry = proto.metadata_props.add()
    entry.key, entry.value = META_KEY, json.dumps(meta)
    proto.producer_name, proto.producer_version = "berrydet", __version__
    onnx.checker.check_model(proto)
    atomic_write_bytes(out, proto.SerializeToString())
    return meta
