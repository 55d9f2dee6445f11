"""Worker processes that render: the one pool helper of berry, with its one recycle policy.

A process that renders plants grows: pybullet does not give back the memory of removed visual shapes
(measured: ~9 MB a plant with TinyRenderer), so every rendering process is replaced after
``PLANTS_PER_PROCESS`` plants. berrydata's collection, berryrl's evaluation, its demonstrations and its
DDPG actor process all follow this policy; a task of theirs is one plant.

``imap(init, initargs, run, tasks, workers)`` runs ``run(state, task)`` for every task, where ``state =
init(*initargs)`` is built once per process (an environment, a renderer). With ``workers`` <= 1 and
``inline`` it runs in the calling process; otherwise in a ``multiprocessing`` pool. The start method:
"fork" where it is safe, "spawn" where the calling process holds a GL context (a forked child must not
inherit one) or where asked (``start="spawn"``: processes that import torch, whose threads do not
survive a fork). An ``init`` that fails is not retried forever (``multiprocessing.Pool`` restarts
failing initializers without end): its error is raised by the process's first task, which ends the map.

A map that ends early (a task's error, the caller leaving the loop, Ctrl-C) does not signal its
workers: it sets a shared flag, the tasks still queued return at once, the running ones finish, and the
workers leave by themselves. ``Pool.terminate()`` relies on SIGTERM, which a process started with SIGTERM
ignored (some CI runners and job schedulers) passes to its children: its workers outlive the
signal and ``terminate()`` waits for them for ever. Workers ignore SIGINT (the caller's Ctrl-C reaches
the whole process group: the caller handles it), and a second Ctrl-C while they finish terminates them.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import sys
from typing import Any, Callable, Iterable, Iterator

__all__ = ["PLANTS_PER_PROCESS", "start_context", "imap"]

PLANTS_PER_PROCESS = 50  # ~450 MB of pybullet's leak per process at most, one process start per 50 plants


def start_context(start: str = "auto") -> mp.context.BaseContext:
    """The multiprocessing context: "auto" is fork unless this process holds a GL context, then spawn."""
    if start == "auto":
        gl = sys.modules.get("berrydata.gl_context")
        start = "spawn" if gl is not None and gl.holds_context() else "fork"
    if start not in ("fork", "spawn", "forkserver"):
        raise ValueError(f"start must be auto, fork, spawn or forkserver, got {start!r}")
    return mp.get_context(start)


class _InitFailed:
    def __init__(self, error: BaseException):
        self.error = error


_STATE: Any = None


_CANCEL: Any = None


class _Skipped:
    """The result of a task that was still queued when the map ended."""


def _init(init: Callable, initargs: tuple, cancel) -> None:
    # No PR_SET_PDEATHSIG here: the pool forks replacement workers from a helper thread, whose end
    # would kill them while they hold the task queue's lock and hang Pool.terminate(). A worker
    # orphaned by a killed parent finishes its task and exits on the broken pipe.
    global _STATE, _CANCEL
    _CANCEL = cancel
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller's Ctrl-C is the caller's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # neither inherited as ignored nor as a forked handler
    try:
        _STATE = init(*initargs)
    except Exception as e:  # noqa: BLE001 - raised by the first task
        _STATE = _InitFailed(e)


def _call(job: tuple[Callable, Any]):
    run, task = job
    if _CANCEL.is_set():
        return _Skipped
    if isinstance(_STATE, _InitFailed):
        raise _STATE.error
    return run(_STATE, task)


def imap(init: Callable, initargs: tuple, run: Callable, tasks: Iterable, workers: int, *, ordered: bool = False,
         inline: bool = True, start: str = "auto", tasks_per_process: int | None = None) -> Iterator:
    """Results of ``run(state, task)`` for each task: in task order if ``ordered``, else as they finish.

    ``init``, ``run`` and the tasks must be picklable (module-level functions, partials of them).
    ``tasks_per_process`` (default ``PLANTS_PER_PROCESS``) is how many tasks a process runs before it is
    replaced. A state with a ``close()`` method is closed when an inline run ends."""
    tasks = list(tasks)
    if not tasks:
        return
    if workers <= 1 and inline:
        state = init(*initargs)
        try:
            for t in tasks:
                yield run(state, t)
        finally:
            if hasattr(state, "close"):
                state.close()
        return
    n = PLANTS_PER_PROCESS if tasks_per_process is None else tasks_per_process
    ctx = start_context(start)
    cancel = ctx.Event()
    pool = ctx.Pool(min(max(1, workers), len(tasks)), initializer=_init, initargs=(init, initargs, cancel),
                    maxtasksperchild=n)
    try:
        jobs = [(run, t) for t in tasks]
        it = pool.imap(_call, jobs, chunksize=1) if ordered else pool.imap_unordered(_call, jobs, chunksize=1)
        yield from it
    except BaseException:
        cancel.set()  # the queued tasks return at once; the running ones finish
        raise
    finally:
        pool.close()  # the workers exit by themselves
        try:
            pool.join()
        except BaseException:  # a second Ctrl-C: do not wait for the running tasks
            pool.terminate()
            pool.join()
            raise
