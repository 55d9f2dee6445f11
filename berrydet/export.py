"""ONNX: a berrydet checkpoint exported for onnxruntime, and the detector that runs it.

    berrydet export runs/x/best.pt --format onnx --out runs/x/best.onnx [--img 320] [--dynamic-batch]
    det = Detector.load("runs/x/best.onnx")      # onnxruntime; the same API as a checkpoint's detector

The graph takes letterboxed images ``images`` (B, 3, S, S) float32 in [0, 1] (``berrydet.data.letterbox``,
done in Python by ``Detector``) and gives three outputs, the decode inside the graph:

* ``raw`` (B, A, S/32, S/32, 5 + C): the head, as ``YOLO.forward`` gives it;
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
import os
import warnings
import weakref
from pathlib import Path

import numpy as np
import torch
from torch import nn

from berrydata.atomic import atomic_write_bytes

from . import __version__
from .checkpoint import load_checkpoint, model_from_checkpoint
from .detector import Detector
from .errors import DetError
from .model import INPUT_MULTIPLE, scores

__all__ = ["ONNX_FORMAT", "OUTPUTS", "export_onnx", "read_metadata", "OnnxDetector"]

ONNX_FORMAT = "berrydet-onnx-1"
OUTPUTS = ("raw", "boxes", "scores")
META_KEY = "berrydet"
OPSET = 17


# onnxruntime is not fork-safe: a forked child that destroys an inherited session joins threads that
# are its parent's and hangs. After a fork, the child keeps its copies of this process's sessions
# alive to its end (never destroyed) and its detectors refuse to run (load them again there). A
# forked child must also end with os._exit, as multiprocessing's do: the interpreter's normal exit
# runs onnxruntime's exit handlers, which wait on the parent's threads and hang (measured, 1.32).
_DETECTORS: "weakref.WeakSet[OnnxDetector]" = weakref.WeakSet()
_INHERITED: list = []


def _after_fork_in_child():
    for det in list(_DETECTORS):
        if det.session is not None:
            _INHERITED.append(det.session)
            det.session = None


os.register_at_fork(after_in_child=_after_fork_in_child)


class _Graph(nn.Module):
    """The exported computation: the model and its decode."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, images):
        raw = self.model(images)
        return (raw, *scores(raw, self.model.anchors, self.model.stride))


def _need(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise DetError(f"this needs {module}: pip install 'berry[onnx]'") from None


def export_onnx(ckpt: str | Path, out: str | Path, img_size: int | None = None, dynamic_batch: bool = False,
                opset: int = OPSET) -> dict:
    """Export checkpoint ``ckpt`` to ``out`` (written atomically); returns the file's metadata."""
    onnx = _need("onnx")
    c = load_checkpoint(ckpt)
    model = model_from_checkpoint(c).eval()
    size = int(img_size or c["img_size"])
    if size < INPUT_MULTIPLE or size % INPUT_MULTIPLE:
        raise DetError(f"--img must be a positive multiple of {INPUT_MULTIPLE}, got {size}")
    meta = {"format": ONNX_FORMAT, "berrydet": __version__, "model": c["model"], "width": c["width"],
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


def _session(path: Path, providers=None):
    ort = _need("onnxruntime")
    if not path.is_file():
        raise DetError(f"ONNX file not found: {path}")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = torch.get_num_threads()  # as torch would (one in berryrl's workers)
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), opts, providers=providers or ["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own Fail/InvalidProtobuf/... classes
        raise DetError(f"{path} is not a readable ONNX model ({type(e).__name__})") from None


def read_metadata(path: str | Path, session=None) -> dict:
    """The berrydet metadata of an exported file (``session``: the file's open onnxruntime session)."""
    s = session if session is not None else _session(Path(path))
    raw = s.get_modelmeta().custom_metadata_map.get(META_KEY)
    try:
        meta = json.loads(raw) if raw else None
    except ValueError:
        meta = None
    if not isinstance(meta, dict) or meta.get("format") != ONNX_FORMAT:
        raise DetError(f"{path} is not a berrydet export (no {ONNX_FORMAT!r} metadata)")
    return meta


def _providers(device) -> tuple[list[str], torch.device]:
    ort = _need("onnxruntime")
    name = str(device) if device is not None else None
    have = ort.get_available_providers()
    if name is None:
        name = "cuda" if "CUDAExecutionProvider" in have else "cpu"
    if name.startswith("cuda"):
        if "CUDAExecutionProvider" not in have:
            raise DetError("onnxruntime here has no CUDA provider (pip install onnxruntime-gpu), use --device cpu")
        return ["CUDAExecutionProvider", "CPUExecutionProvider"], torch.device("cpu")
    if name != "cpu":
        raise DetError(f"an ONNX detector runs on 'cpu' or 'cuda', got {name!r}")
    return ["CPUExecutionProvider"], torch.device("cpu")


class OnnxDetector(Detector):
    """``Detector`` over an exported file: the same ``detect`` and ``max_confidence`` (letterbox and NMS
    in Python, the network and its decode in onnxruntime). Outputs are CPU tensors."""

    def __init__(self, path: str | Path, device=None, img_size: int | None = None, conf_thresh: float = 0.01,
                 nms_iou: float = 0.4):
        providers, self.device = _providers(device)
        self.path = Path(path)
        self.session = _session(self.path, providers)
        self.meta = read_metadata(self.path, self.session)
        if img_size is not None and int(img_size) != self.meta["img_size"]:
            raise DetError(f"{self.path} was exported at {self.meta['img_size']} px; export it again with "
                           f"--img {img_size} to run at {img_size} px")
        self.model = None  # no torch module: the graph is the session's
        self.memory_format = torch.contiguous_format
        self.img_size, self.class_names = int(self.meta["img_size"]), list(self.meta["class_names"])
        self.category_ids = [int(c) for c in self.meta["category_ids"]]
        self.conf_thresh, self.nms_iou = conf_thresh, nms_iou
        self.max_batch = None if self.meta["dynamic_batch"] else 1
        self._outputs = [o.name for o in self.session.get_outputs()]
        if set(OUTPUTS) - set(self._outputs):
            raise DetError(f"{self.path} lacks the outputs {', '.join(sorted(set(OUTPUTS) - set(self._outputs)))}")
        _DETECTORS.add(self)

    def at_size(self, img_size: int) -> "Detector":
        if int(img_size) == self.img_size:
            return self
        raise DetError(f"{self.path} was exported at {self.img_size} px; export it again with --img {img_size}")

    def run(self, x: torch.Tensor) -> dict[str, np.ndarray]:
        """The graph's outputs for a batch of letterboxed inputs (B, 3, S, S) in [0, 1]."""
        if self.session is None:
            raise DetError(f"the ONNX detector of {self.path} was loaded before this process forked: "
                           f"load it again here (onnxruntime sessions do not survive a fork)")
        x = np.ascontiguousarray(x.cpu().numpy(), dtype=np.float32)
        step = self.max_batch or len(x)
        parts = [self.session.run(list(OUTPUTS), {"images": x[i:i + step]}) for i in range(0, len(x), step)]
        return {n: np.concatenate([p[k] for p in parts]) for k, n in enumerate(OUTPUTS)}

    def forward(self, x: torch.Tensor):
        o = self.run(x)
        return torch.from_numpy(o["boxes"]), torch.from_numpy(o["scores"])
