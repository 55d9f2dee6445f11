"""An agent's validation on the validation plants: ``validate``, in this process alone or shared with the
worker processes of a ``ValidationPool``; ``Validator``, a training run's validations as ``berryrl train
--validation-workers`` lays them out (the shares, their environments and torch threads).

``validate`` runs an agent's deterministic actor on the validation plants. In one process its
environments step together, one batched actor and oracle call a step, but the rest of a step (the
scene's draw calls, the visibility, Python) runs on one core. With a ``ValidationPool`` of P worker
processes, the plants are dealt into P + 1 shares (plant k to share k mod (P + 1)): share 0 runs in
the calling process, share w in worker w, all at once. Each worker holds its environments (made once,
by the picklable ``make_env``) and a copy of the actor, whose weights it is sent with every job.

A share's episodes are those its environments give stepped together, so a validation's numbers
depend on the number of shares and of environments a share (the batch a step's actor and oracle
see), up to the last bits of a batched network, and not on timing: the same pool size gives the
same numbers run after run, and ``validate_shares`` without a pool gives them in one process, share
after share.
"""

from __future__ import annotations

import multiprocessing as mp
import queue as queue_mod
from typing import Callable

import numpy as np
import torch

from berrydet.device import conv_memory_format

from .networks import Actor, act_batch

__all__ = ["VALIDATION_ENVS", "Validator", "ValidationPool", "validate", "shares_of", "validate_shares",
           "episodes_summary"]

VALIDATION_ENVS = 8  # environments a validation steps together, over all its shares (one batched actor and oracle call a step)


def shares_of(n: int, shares: int) -> list[list[int]]:
    """Episode indices 0..n-1 dealt into ``shares`` shares: episode k to share k mod shares."""
    return [list(range(w, n, shares)) for w in range(shares)]


def actor_params(agent) -> dict:
    """The actor's weights as numpy arrays (what a worker is sent)."""
    return {k: v.detach().cpu().numpy().copy() for k, v in agent.actor.state_dict().items()}


def _worker_main(make_env, n_envs: int, kwargs: dict, threads: int, jobs, results) -> None:
    from .env import rollouts

    torch.set_num_threads(threads)
    envs = []
    try:
        envs = [make_env() for _ in range(n_envs)]
        actor = Actor(**kwargs).to(memory_format=conv_memory_format("cpu"))
        results.put(("ready", None))
        while (job := jobs.get()) is not None:
            params, seeds, plant_ids = job
            actor.load_state_dict({k: torch.from_numpy(v) for k, v in params.items()})
            eps = rollouts(envs, lambda obs: act_batch(actor, obs, torch.device("cpu")), seeds, plant_ids)
            results.put(("done", eps))
    except BaseException as e:  # the caller raises it, in one line
        results.put(("error", f"{type(e).__name__}: {e}"))
    finally:
        for env in envs:
            env.close()


class ValidationPool:
    """``processes`` worker processes, each with ``envs`` environments of ``make_env()`` and
    ``threads`` torch threads, started at once (they build their environments while the caller goes
    on). ``submit(agent, seeds, plant_ids)`` gives each worker its job (a list per worker), ``collect()``
    waits for their episodes. ``close()`` stops them (also on leaving a ``with`` block)."""

    def __init__(self, make_env: Callable, agent, processes: int = 1, envs: int = 4, threads: int = 1):
        if not (isinstance(processes, int) and processes >= 1):
            raise ValueError(f"processes must be an integer >= 1, got {processes!r}")
        self.processes = processes
        ctx = mp.get_context("spawn")
        self._jobs = [ctx.Queue() for _ in range(processes)]
        self._results = [ctx.Queue() for _ in range(processes)]
        self._procs = [ctx.Process(target=_worker_main, daemon=True,
                                   args=(make_env, envs, agent.actor_kwargs(), threads, self._jobs[w],
                                         self._results[w]))
                       for w in range(processes)]
        self._closed = False
        self._sent = [False] * processes
        for p in self._procs:
            p.start()

    def _get(self, w: int):
        """Worker w's next message; an error or a dead worker raises RuntimeError."""
        while True:
            try:
                kind, payload = self._results[w].get(timeout=1.0)
            except queue_mod.Empty:
                p = self._procs[w]
                if not p.is_alive():
                    raise RuntimeError(f"validation process {w} died (exit code {p.exitcode})") from None
                continue
            if kind == "error":
                raise RuntimeError(f"validation process {w} failed: {payload}")
            return kind, payload

    def submit(self, agent, seeds: list, plant_ids: list) -> None:
        """Worker w runs the episodes of ``seeds[w]`` on ``plant_ids[w]`` with ``agent``'s actor as it is now."""
        params = actor_params(agent)
        self._sent = [bool(seeds[w]) for w in range(self.processes)]
        for w in range(self.processes):
            if self._sent[w]:
                self._jobs[w].put((params, [int(s) for s in seeds[w]], [int(p) for p in plant_ids[w]]))

    def collect(self) -> list[list]:
        """Each worker's episodes of the last ``submit``, in its plants' order."""
        out = []
        for w in range(self.processes):
            if not self._sent[w]:
                out.append([])
                continue
            kind, payload = self._get(w)
            while kind == "ready":  # the worker's environments were built
                kind, payload = self._get(w)
            out.append(payload)
        return out

    def close(self) -> None:
        """Stop the workers (a second call does nothing)."""
        if self._closed:
            return
        self._closed = True
        for q, p in zip(self._jobs, self._procs):
            if p.is_alive():
                q.put(None)
        for p in self._procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
                p.join()
        for q in self._jobs + self._results:
            q.cancel_join_thread()  # a job that a failed worker never read must not hold this process
            q.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def validate_shares(share_envs: list, agent, seeds: list[int], plant_ids: list[int],
                    pool: ValidationPool | None = None) -> list:
    """The episodes of plants ``plant_ids`` (episode k reset with ``seeds[k]``) dealt into shares
    (``shares_of``), in plant order: the first ``len(share_envs)`` shares run here, one after another,
    share w in the environments ``share_envs[w]``; with ``pool`` its workers run one share each
    (the last ``pool.processes`` shares) at the same time."""
    from .env import rollouts

    here = len(share_envs)
    shares = shares_of(len(plant_ids), here + (pool.processes if pool is not None else 0))
    seeds_w = [[seeds[k] for k in s] for s in shares]
    plants_w = [[plant_ids[k] for k in s] for s in shares]
    if pool is not None:
        pool.submit(agent, seeds_w[here:], plants_w[here:])
    got = [rollouts(share_envs[w], agent.act_many, seeds_w[w], plants_w[w]) if shares[w] else []
           for w in range(here)]
    if pool is not None:
        got += pool.collect()
    out: list = [None] * len(plant_ids)
    for s, eps in zip(shares, got):
        for k, e in zip(s, eps):
            out[k] = e
    return out


def episodes_summary(eps: list) -> dict:
    """A validation's figures: mean return, mean steps to the first reward, share without one."""
    got = [e.first_reward for e in eps if e.first_reward > 0]
    return {"mean_return": float(np.mean([e.ret for e in eps])),
            "mean_steps_to_reward": float(np.mean(got)) if got else float("nan"),
            "share_without_reward": 1.0 - len(got) / len(eps)}


def validate(env, agent, episodes: int, seed: int = 0, pool: ValidationPool | None = None) -> dict:
    """The deterministic actor on validation plants VALID_PLANT_BASE + k (never trained on, never used
    by the final evaluation), episode k reset with seed + k: mean return, mean steps to the first
    reward, share without one. ``env``: an environment, or several stepped together (``env.rollouts``).
    With ``pool`` (a ``ValidationPool`` of P processes) the plants are dealt into P + 1 shares, share 0
    run in ``env`` here and the others in the pool's workers at the same time."""
    from .env import VALID_PLANT_BASE

    envs = list(env) if isinstance(env, (list, tuple)) else [env]
    eps = validate_shares([envs], agent, [seed + k for k in range(episodes)],
                          [VALID_PLANT_BASE + k for k in range(episodes)], pool)
    return episodes_summary(eps)


class Validator:
    """A training run's validation on ``episodes`` validation plants, as ``berryrl train
    --validation-workers workers`` runs it: with ``workers`` P > 0 (and at least two plants) the plants
    dealt into P + 1 shares, one here and one in each process of a ``ValidationPool``, each in
    ``VALIDATION_ENVS // (P + 1)`` environments of ``make_env()`` (no more than its plants), with
    ``threads`` torch threads divided among them; with 0, all here in ``VALIDATION_ENVS`` environments on
    every thread. The environments and the pool are made at the first call and kept to ``close()``."""

    def __init__(self, make_env: Callable, episodes: int, workers: int, threads: int):
        self.make_env, self.episodes = make_env, int(episodes)
        self.workers = int(workers) if episodes >= 2 else 0
        shares = shares_of(self.episodes, self.workers + 1)
        per = max(1, VALIDATION_ENVS // (self.workers + 1))
        self.envs_here = min(len(shares[0]), per)
        self.envs_a_worker = min(len(shares[1]), per) if self.workers else 0
        self.threads = max(1, int(threads) // (self.workers + 1))
        self.envs: list = []
        self.pool: ValidationPool | None = None

    def __call__(self, agent, seed: int = 0, episodes: int | None = None) -> dict:
        """``validate``'s dict; ``episodes``: other than its own plants, in the same environments (a warm-up)."""
        if self.workers and self.pool is None:  # its workers build their environments while this one does
            self.pool = ValidationPool(self.make_env, agent, self.workers, envs=self.envs_a_worker, threads=self.threads)
        self.envs = self.envs or [self.make_env() for _ in range(self.envs_here)]
        before = torch.get_num_threads()
        torch.set_num_threads(self.threads)
        try:
            return validate(self.envs, agent, self.episodes if episodes is None else episodes, seed, self.pool)
        finally:
            torch.set_num_threads(before)

    def close(self) -> None:
        for env in self.envs:
            env.close()
        self.envs = []
        if self.pool is not None:
            self.pool.close()
            self.pool = None
