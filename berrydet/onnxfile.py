"""The ONNX file of a berrydet export, as written by ``berrydet.export`` and read by
``berrydet.detector.OnnxDetector``: its outputs, its metadata, and onnxruntime sessions over it.

Running needs ``onnxruntime``, exporting ``onnx`` (``pip install 'berry[onnx]'``); both are imported
only when used.
"""

from __future__ import annotations

import json
import os
import weakref
from pathlib import Path

import torch

from .errors import DetError

__all__ = ["ONNX_FORMAT", "OUTPUTS", "META_KEY", "OPSET", "read_metadata", "open_session", "providers",
           "need", "track"]

ONNX_FORMAT = "berrydet-onnx-1"
OUTPUTS = ("raw", "boxes", "scores")
META_KEY = "berrydet"
OPSET = 17


# onnxruntime is not fork-safe: a forked child that destroys an inherited session joins threads that
# are its parent's and hangs. After a fork, the child keeps its copies of this process's sessions
# alive to its end (never destroyed) and its detectors refuse to run (load them again there). A
# forked child must also end with os._exit, as multiprocessing's do: the interpreter's normal exit
# runs onnxruntime's exit handlers, which wait on the parent's threads and hang (measured, 1.32).
_DETECTORS: "weakref.WeakSet" = weakref.WeakSet()  # the OnnxDetectors of this process
_INHERITED: list = []


def _after_fork_in_child():
    for det in list(_DETECTORS):
        if det.session is not None:
            _INHERITED.append(det.session)
            det.session = None


os.register_at_fork(after_in_child=_after_fork_in_child)


def track(detector) -> None:
    """Keep ``detector`` (an object with a ``session``) safe across a fork: see above."""
    _DETECTORS.add(detector)


def need(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise DetError(f"this needs {module}: pip install 'berry[onnx]'") from None


def open_session(path: Path, providers=None):
    ort = need("onnxruntime")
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
    s = session if session is not None else open_session(Path(path))
    raw = s.get_modelmeta().custom_metadata_map.get(META_KEY)
    try:
        meta = json.loads(raw) if raw else None
    except ValueError:
        meta = None
    if not isinstance(meta, dict) or meta.get("format") != ONNX_FORMAT:
        raise DetError(f"{path} is not a berrydet export (no {ONNX_FORMAT!r} metadata)")
    return meta


def providers(device) -> tuple[list[str], torch.device]:
    ort = need("onnxruntime")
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
