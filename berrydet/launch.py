"""``berrydet train --nproc N``: training on N processes of this machine through torch's elastic
launcher (torchrun's engine), each rank running ``berrydet.train.train`` under ``berrydet.distributed``.
"""

from __future__ import annotations

import logging
import os
import signal
import uuid

import torch

from .device import device_count
from .errors import DetError
from .train import train

__all__ = ["launch"]


def _rank_main(cfg, progress: bool):
    """One rank of a ``launch``: threads shared out over the ranks, rank 0 prints."""
    local_world = int(os.environ.get("LOCAL_WORLD_SIZE", "1"))
    kind, n = device_count(cfg.device)
    if kind == "CPU cores":
        torch.set_num_threads(max(1, n // local_world))
    main = int(os.environ.get("RANK", "0")) == 0
    return train(cfg, progress=progress and main, log=print if main else (lambda *a, **k: None))


def launch(cfg, nproc: int, progress: bool = True) -> dict:
    """Train ``cfg`` on ``nproc`` processes of this machine (torch's elastic launcher, torchrun's
    engine: a rendezvous on a free local port); returns rank 0's last history row."""
    from torch.distributed.elastic.multiprocessing.errors import ChildFailedError
    from torch.distributed.launcher.api import LaunchConfig, elastic_launch

    kind, have = device_count(cfg.device)
    if nproc < 1 or nproc > have:
        raise DetError(f"--nproc {nproc} is more than the {have} {kind} here" if nproc > have else "--nproc must be >= 1")
    if cfg.batch % nproc:
        raise DetError(f"--batch {cfg.batch} does not split evenly over --nproc {nproc} processes")
    lc = LaunchConfig(min_nodes=1, max_nodes=1, nproc_per_node=nproc, run_id=str(uuid.uuid4()),
                      rdzv_backend="c10d", rdzv_endpoint="localhost:0", max_restarts=0, monitor_interval=0.5)
    quiet = [logging.getLogger(n) for n in ("torch.distributed", "torch.multiprocessing")]
    levels = [q.level for q in quiet]
    # torch's launcher installs its own SIGTERM, SIGINT, SIGHUP and SIGQUIT handlers and leaves them:
    # a process forked later would inherit a SIGTERM that raises instead of ending it (Pool.terminate
    # then waits on it for ever). They are put back as they were.
    signals = [getattr(signal, n) for n in ("SIGTERM", "SIGINT", "SIGHUP", "SIGQUIT") if hasattr(signal, n)]
    handlers = [signal.getsignal(s_) for s_ in signals]
    try:
        for q in quiet:  # a failed rank is reported below in one line, not by the launcher's tracebacks
            q.setLevel(logging.CRITICAL)
        out = elastic_launch(lc, _rank_main)(cfg, progress)
    except ChildFailedError as e:
        rank, failure = min(e.failures.items())
        raise DetError(f"rank {rank} of {nproc} failed: {_failure_message(failure)}") from None
    finally:
        for q, level in zip(quiet, levels):
            q.setLevel(level)
        for s_, h in zip(signals, handlers):
            if h is not None:
                signal.signal(s_, h)
    return out[0]


def _failure_message(failure) -> str:
    """The first line of a failed rank's exception (``DetError: `` left out), or its exit code."""
    msg = failure.message
    if isinstance(msg, dict):
        msg = msg.get("message", "")
    msg = str(msg or "").strip()
    if not msg or msg.startswith("To enable traceback"):
        return f"exit code {failure.exitcode}"
    msg = msg.splitlines()[0]
    return msg.removeprefix("DetError: ")
