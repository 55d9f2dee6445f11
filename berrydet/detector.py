"""The reward oracle: one small object answering "how confident are you that a ripe berry is here?".

    det = Detector.load("runs/x/best.pt")          # CUDA when present
    det.max_confidence(images, category="ripe")   # one float per image, batched, no grad
    det.detect(images)                            # boxes (K, 4) xyxy original pixels, scores, classes
    det.category_ids[c]                           # the COCO category id of class c (from the checkpoint)
    Detector.load("runs/x/best.onnx")             # an export (berrydet.export): onnxruntime, the same API
    Detector.load("runs/x/best.pt", precision="bf16")  # the network under bf16 autocast (the decode in fp32)
    Detector.load("runs/x/best.pt", tta=True)       # test-time augmentation: each image and its mirror

Images are uint8 HWC RGB numpy arrays of any size (a list, or one (N, H, W, 3) array).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from .checkpoint import load_checkpoint, model_from_checkpoint
from .data import letterbox, unletterbox
from .device import autocast_dtype, conv_memory_format, pick_device
from .errors import DetError
from .model import INPUT_MULTIPLE, Detections, confidences, fused_for_inference, postprocess_scores, scores
from .onnxfile import OUTPUTS, open_session, providers, read_metadata, track

__all__ = ["Detector", "OnnxDetector"]


class Detector:
    """A model with its input size and classes. ``category_ids`` are the COCO ids of ``class_names`` (as
    the checkpoint stores them; ``None`` for a model built in memory without them). ``precision``: the
    network's arithmetic (``berrydet.device.autocast_dtype``): fp32 (the default), bf16 (on a CPU with
    AMX, 2.3x faster at batch 1) or fp16 (CUDA), or auto (as training's); the decode is fp32 always.
    ``tta``: test-time augmentation, each image run with its left-right mirror (one batch of twice the
    images, twice the time) and the mirror's predictions mapped back beside the image's, so NMS keeps the
    better of the two boxes of an object and ``max_confidence`` is the higher of the two views'."""

    def __init__(self, model, img_size: int, class_names, device=None, conf_thresh: float = 0.01,
                 nms_iou: float = 0.4, category_ids=None, precision: str = "fp32", tta: bool = False):
        self.device = pick_device(device)
        self.precision, self.autocast = precision, autocast_dtype(self.device, precision)  # autocast None: fp32
        # an inference copy, BatchNorms folded into their convs (``fused_for_inference``: 0.9x the time of a
        # frame, the same outputs to ~1e-6); ``model`` itself is not changed
        self.model = fused_for_inference(model).to(self.device)
        # on a CPU, convolutions and pools run 1.2-1.3x faster on NHWC tensors (the same outputs to ~1e-6)
        self.memory_format = conv_memory_format(self.device)
        self.model = self.model.to(memory_format=self.memory_format)
        self.img_size, self.class_names = int(img_size), list(class_names)
        if self.img_size < INPUT_MULTIPLE or self.img_size % INPUT_MULTIPLE:
            raise DetError(f"the input size must be a positive multiple of {INPUT_MULTIPLE}, got {img_size}")
        self.category_ids = None if category_ids is None else [int(c) for c in category_ids]
        if self.category_ids is not None and len(self.category_ids) != len(self.class_names):
            raise DetError(f"{len(self.category_ids)} category ids for {len(self.class_names)} classes")
        self.conf_thresh, self.nms_iou, self.tta = conf_thresh, nms_iou, bool(tta)

    @classmethod
    def load(cls, ckpt, device=None, img_size: int | None = None, **kw) -> "Detector":
        """The detector of a berrydet checkpoint, at its training input size or at ``img_size`` (a
        multiple of the model's stride: the model is fully convolutional); of a ``.onnx`` export
        (``berrydet.export.OnnxDetector``, onnxruntime) at its exported size."""
        if str(ckpt).endswith(".onnx"):
            return OnnxDetector(ckpt, device, img_size, **kw)
        c = load_checkpoint(ckpt)
        return cls(model_from_checkpoint(c), img_size or c["img_size"], c["class_names"], device,
                   category_ids=c["category_ids"], **kw)

    def at_size(self, img_size: int) -> "Detector":
        """The same detector at another input size (the same model and classes)."""
        return Detector(self.model, img_size, self.class_names, self.device, self.conf_thresh, self.nms_iou,
                        self.category_ids, self.precision, self.tta)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Letterboxed inputs (B, 3, S, S) in [0, 1] -> boxes (B, N, 4) xyxy input pixels and confidences
        (B, N, C), objectness x class probability (with ``tta``, N is twice the cells: the image's
        predictions, then its mirror's mapped back)."""
        if not self.tta:
            return self._forward(x)
        n, side = len(x), x.shape[-1]
        boxes, conf = self._forward(_with_mirror(x))
        back = torch.stack([side - boxes[n:, :, 2], boxes[n:, :, 1], side - boxes[n:, :, 0], boxes[n:, :, 3]], -1)
        return _beside(torch.cat([boxes[:n], back]), n), _beside(conf, n)

    def _forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``forward`` of the inputs as they are."""
        return scores(self._raw(x), self.model.anchors, self.model.stride, self.model.xy_scale, self.model.box_bins)

    def _raw(self, x: torch.Tensor) -> torch.Tensor:
        """The network's raw head in fp32 (the network under this detector's autocast)."""
        with torch.autocast(self.device.type, dtype=self.autocast, enabled=self.autocast is not None):
            raw = self.model(x)
        return raw.float()

    def _batch(self, images):
        if isinstance(images, np.ndarray) and images.ndim == 3:
            images = [images]
        xs, metas = [], []
        for im in images:
            im = np.asarray(im)
            if im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
                raise DetError(f"images must be uint8 HWC RGB arrays, got {im.dtype} {im.shape}")
            lb, s, pad = letterbox(im, self.img_size)
            xs.append(torch.from_numpy(lb).permute(2, 0, 1))
            metas.append((s, pad))
        x = torch.stack(xs).to(self.device).float().div_(255.0).contiguous(memory_format=self.memory_format)
        return x, metas

    @torch.no_grad()
    def detect(self, images, conf_thresh: float | None = None) -> list[Detections]:
        """Detections per image in original pixels (classes index ``class_names``)."""
        x, metas = self._batch(images)
        dets = postprocess_scores(*self.forward(x), self.conf_thresh if conf_thresh is None else conf_thresh,
                                  self.nms_iou)
        return [Detections(unletterbox(d.boxes, s, pad).cpu(), d.scores.cpu(), d.classes.cpu())
                for d, (s, pad) in zip(dets, metas)]

    def confidences(self, x: torch.Tensor) -> torch.Tensor:
        """Letterboxed inputs -> confidences (B, N, C), ``forward``'s second output without decoding the
        boxes (``model.confidences``)."""
        if not self.tta:
            return self._confidences(x)
        return _beside(self._confidences(_with_mirror(x)), len(x))

    def _confidences(self, x: torch.Tensor) -> torch.Tensor:
        return confidences(self._raw(x), self.model.box_bins)

    @torch.no_grad()
    def max_confidence(self, images, category: str = "ripe") -> np.ndarray:
        """Per image, the highest objectness x class probability of ``category`` over all cells: (N,) float.

        This is the paper's P_max (before NMS, which cannot raise the maximum)."""
        if category not in self.class_names:
            raise DetError(f"unknown category {category!r} (known: {', '.join(self.class_names)})")
        c = self.class_names.index(category)
        x, _ = self._batch(images)
        return self.confidences(x)[..., c].max(1).values.cpu().numpy().astype(np.float64)


def _with_mirror(x: torch.Tensor) -> torch.Tensor:
    """A batch (B, 3, S, S) and its left-right mirrors: (2B, 3, S, S), the mirrors second."""
    return torch.cat([x, x.flip(-1)])


def _beside(t: torch.Tensor, n: int) -> torch.Tensor:
    """Per-cell outputs (2B, N, K) of ``_with_mirror``'s batch -> (B, 2N, K): each image's cells, then its mirror's."""
    return torch.cat([t[:n], t[n:]], 1)


class OnnxDetector(Detector):
    """``Detector`` over an exported file: the same ``detect`` and ``max_confidence`` (letterbox and NMS
    in Python, the network and its decode in onnxruntime). Outputs are CPU tensors."""

    def __init__(self, path: str | Path, device=None, img_size: int | None = None, conf_thresh: float = 0.01,
                 nms_iou: float = 0.4, precision: str = "fp32", tta: bool = False):
        if precision != "fp32":
            raise DetError(f"an ONNX export runs in fp32 (its graph's arithmetic), not {precision}: load the "
                           f"checkpoint for --precision {precision}")
        providers_, self.device = providers(device)
        self.precision, self.autocast = "fp32", None
        self.path = Path(path)
        self.session = open_session(self.path, providers_)
        self.meta = read_metadata(self.path, self.session)
        if img_size is not None and int(img_size) != self.meta["img_size"]:
            raise DetError(f"{self.path} was exported at {self.meta['img_size']} px; export it again with "
                           f"--img {img_size} to run at {img_size} px")
        self.model = None  # no torch module: the graph is the session's
        self.memory_format = torch.contiguous_format
        self.img_size, self.class_names = int(self.meta["img_size"]), list(self.meta["class_names"])
        self.category_ids = [int(c) for c in self.meta["category_ids"]]
        self.conf_thresh, self.nms_iou, self.tta = conf_thresh, nms_iou, bool(tta)
        self.max_batch = None if self.meta["dynamic_batch"] else 1
        self._outputs = [o.name for o in self.session.get_outputs()]
        if set(OUTPUTS) - set(self._outputs):
            raise DetError(f"{self.path} lacks the outputs {', '.join(sorted(set(OUTPUTS) - set(self._outputs)))}")
        track(self)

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

    def _forward(self, x: torch.Tensor):
        o = self.run(x)
        return torch.from_numpy(o["boxes"]), torch.from_numpy(o["scores"])

    def _confidences(self, x: torch.Tensor) -> torch.Tensor:
        return self._forward(x)[1]
