"""The torch device a command runs on: one home for the choice, shared by training, the detector and
berryrl (no training code is imported to pick a device)."""

from __future__ import annotations

import os

import torch

from .errors import DetError

__all__ = ["pick_device", "device_count", "native_bf16", "autocast_dtype", "conv_memory_format"]


def pick_device(name: str | None = None) -> torch.device:
    """``name`` as a torch device (a one-line ``DetError`` for an unknown one); None: CUDA when present."""
    if name:
        try:
            return torch.device(name)
        except RuntimeError:
            raise DetError(f"unknown device {name!r}") from None
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def device_count(device: str | None) -> tuple[str, int]:
    """(kind, how many processes it can take): CUDA GPUs, or this machine's CPU cores."""
    d = pick_device(device)
    if d.type == "cuda":
        return "GPUs", torch.cuda.device_count()
    return "CPU cores", len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def native_bf16() -> bool:
    """Whether this CPU computes bf16 natively (AMX tiles or AVX512-BF16), so that bf16 autocast is faster
    than fp32 (without it, bf16 is emulated and slower), and torch and oneDNN are not held below those
    instructions (``ATEN_CPU_CAPABILITY``, ``ONEDNN_MAX_CPU_ISA``: a run held to an older CPU's kernels,
    ``berryrl.reproduce.simd``, computes as that CPU would, in fp32; held at AVX2 on an AVX512-BF16 CPU,
    bf16 training steps took about 9x as long as unheld)."""
    cpu = getattr(torch, "cpu", None)
    if not any(bool(getattr(cpu, f, lambda: False)()) for f in ("_is_amx_tile_supported", "_is_avx512_bf16_supported")):
        return False
    isa = (os.environ.get("ONEDNN_MAX_CPU_ISA") or os.environ.get("DNNL_MAX_CPU_ISA") or "ALL").upper()  # DNNL_: its old name
    return str(torch.backends.cpu.get_cpu_capability()).upper().startswith("AVX512") and (
        isa == "ALL" or "BF16" in isa or "AMX" in isa)


def autocast_dtype(device: torch.device, precision: str = "auto") -> torch.dtype | None:
    """The dtype of a ``--precision`` on ``device`` (None: fp32, no autocast); "auto": fp16 on CUDA, bf16 on
    a CPU with native bf16, else fp32. fp16 needs CUDA (a one-line ``DetError`` otherwise)."""
    if precision == "auto":
        precision = "fp16" if device.type == "cuda" else "bf16" if device.type == "cpu" and native_bf16() else "fp32"
    if precision == "fp16" and device.type != "cuda":
        raise DetError(f"--precision fp16 needs a CUDA device (this run is on {device}); use bf16 or fp32")
    return {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}[precision]


def conv_memory_format(device: "torch.device | str") -> torch.memory_format:
    """The memory format convolutional networks run in on ``device``: NHWC (channels_last) on a CPU, where
    oneDNN's convolutions need no reorder of their inputs and weights (a detector's frame 1.2-1.3x faster,
    berryrl's update 1.29x: docs/experiments/2026-12-24-nhwc-learner.md), the default NCHW elsewhere. A
    module moved to it keeps its parameters' values and names: its checkpoints load into either format."""
    return torch.channels_last if torch.device(device).type == "cpu" else torch.contiguous_format
