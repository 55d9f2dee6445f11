"""The torch device a command runs on: one home for the choice, shared by training, the detector and
berryrl (no training code is imported to pick a device)."""

from __future__ import annotations

import os

import torch

from .errors import DetError

__all__ = ["pick_device", "device_count"]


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
