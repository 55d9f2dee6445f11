"""berrydata.pool: the one worker-pool helper (recycling, failing initializers, order, inline runs)."""

import multiprocessing
import os
import subprocess
import sys
import time

import pytest

from berrydata import pool


class _State:
    closed = []

    def __init__(self, tag):
        self.tag = tag

    def close(self):
        _State.closed.append(self.tag)


def _make(tag):
    return _State(tag)


def _fail(tag):
    raise RuntimeError(f"cannot start {tag}")


def _pid(state, task):
    return task, state.tag, os.getpid()


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_processes_are_replaced_after_their_share_of_tasks(start):
    out = list(pool.imap(_make, ("s",), _pid, range(6), 1, ordered=True, inline=False, start=start,
                         tasks_per_process=2))
    assert [t for t, _, _ in out] == list(range(6)) and {tag for _, tag, _ in out} == {"s"}
    pids = [p for _, _, p in out]
    assert len(set(pids)) == 3 and pids[0] == pids[1] != pids[2] == pids[3] != pids[4] == pids[5]
    assert os.getpid() not in pids


def test_the_default_recycle_policy_is_read_when_the_pool_starts(monkeypatch):
    monkeypatch.setattr(pool, "PLANTS_PER_PROCESS", 1)
    pids = [p for _, _, p in pool.imap(_make, ("s",), _pid, range(3), 1, inline=False)]
    assert len(set(pids)) == 3


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_a_failing_initializer_fails_the_first_task_instead_of_restarting_forever(start):
    with pytest.raises(RuntimeError, match="cannot start x"):
        list(pool.imap(_fail, ("x",), _pid, range(4), 2, inline=False, start=start))


def test_unordered_results_are_all_there_and_inline_runs_close_their_state():
    got = sorted(t for t, _, _ in pool.imap(_make, ("u",), _pid, range(7), 2))
    assert got == list(range(7))
    _State.closed.clear()
    out = list(pool.imap(_make, ("inline",), _pid, [3, 1, 2], 1))
    assert [t for t, _, _ in out] == [3, 1, 2] and {p for _, _, p in out} == {os.getpid()}
    assert _State.closed == ["inline"]
    assert list(pool.imap(_make, ("none",), _pid, [], 2)) == []


def _logged(state, task):
    with open(state.tag, "a") as f:
        f.write(f"{task}\n")
    time.sleep(0.2)
    return task


def test_leaving_the_loop_early_ends_the_workers_without_running_the_queued_tasks(tmp_path):
    log = tmp_path / "ran"
    it = pool.imap(_make, (str(log),), _logged, range(200), 2, inline=False)
    assert next(it) in (0, 1)
    it.close()  # the caller leaves: the running tasks finish, the queued ones are skipped
    assert not [p for p in multiprocessing.active_children() if p.name.startswith("ForkPoolWorker")]
    assert len(log.read_text().split()) < 100  # 200 tasks: 20 s of them, had they run


_IGNORING_SIGTERM = """
import signal, sys
signal.signal(signal.SIGTERM, signal.SIG_IGN)
sys.path.insert(0, {tests!r})
import test_pool
from berrydata import pool
for start in ("fork", "spawn"):
    try:
        list(pool.imap(test_pool._fail, ("x",), test_pool._pid, range(4), 2, inline=False, start=start))
    except RuntimeError as e:
        print(start, e)
"""


def test_a_map_that_fails_ends_in_a_process_that_ignores_sigterm():
    # some CI runners start their jobs with SIGTERM ignored, which Pool.terminate() cannot kill through
    code = _IGNORING_SIGTERM.format(tests=os.path.dirname(__file__))
    for _ in range(3):  # the hang was a race: a spawned worker still starting when the map failed
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0 and res.stdout.split("\n")[:2] == ["fork cannot start x", "spawn cannot start x"], res
