"""Where DDPG's experience comes from: episodes rolled in this process, or in actor processes.

Both sources yield the same events, in the order the learner handles them, each tagged with the
index of the environment (the actor) it came from, its replay stream:

* ``("start", obs, i)``: an episode starts (its first observation);
* ``("step", (action, reward, next_obs, terminated, truncated), i)``: one environment step;
* ``("episode", Episode, i)``: the episode ended (``berryrl.episode``; an episode cut short by the end
  of training or by a recycled actor is not reported).

Exploration: ``OUNoise`` (the paper's) or ``GaussianNoise`` (decaying), ``make_noise(cfg, rng)``; each
environment has its own noise process and generator.

``serial_rollouts`` steps N environments in this process between the learner's updates, all N at
once with one oracle call (``env.step_many``: the detector's batch), then hands their steps to the
learner in order: one process, deterministic. ``ActorProcess`` runs N actor processes, each with its
own environment and a copy of the actor, refreshed from shared memory whenever the learner publishes
new weights (``stepped``). The ratio of updates to environment steps stays exact: every actor claims
each step from one shared counter, which may run at most ``cfg.max_lag`` steps ahead of the steps the
learner has handled (and owes updates for). Each actor process is replaced after
``episodes_per_process`` episodes (``berrydata.pool.PLANTS_PER_PROCESS`` by default: the renderer's
memory policy), each generation with its own environment seed and noise stream.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import queue as queue_mod
import time
from typing import Callable, Iterator

import numpy as np
import torch

from berrydet.device import conv_memory_format

from .episode import Episode
from .networks import Actor, to_tensor_images

__all__ = ["serial_rollouts", "ActorProcess", "OUNoise", "GaussianNoise", "make_noise", "actor_seeds"]


def actor_seeds(seed: int, env_seed: int, actor: int, generation: int = 0) -> tuple[int, np.random.SeedSequence]:
    """Environment seed and noise seed sequence of actor ``actor``'s ``generation``-th process (actor 0,
    generation 0 is the single actor of a one-actor run)."""
    env = env_seed + 7919 * generation + 104_729 * actor
    words = [seed, 7] + ([generation] if generation or actor else []) + ([actor] if actor else [])
    return env, np.random.SeedSequence(words)


def serial_rollouts(envs, act: Callable, noises, rngs, warmup: int, seeds, claim: Callable) -> Iterator[tuple]:
    """Roll episodes in ``envs`` (a list, or one environment), env i's first reset with ``seeds[i]``:
    actions uniform in [-1, 1] while the global step is below ``warmup``, then ``act(obs)`` plus env i's
    ``noises[i](step)``, clipped, drawn from ``rngs[i]``. Before each step, ``claim()`` gives the global
    index of the step to take, or None: stop. Several environments step together (``env.step_many``)."""
    from .env import step_many

    if not isinstance(envs, (list, tuple)):
        envs, noises, rngs, seeds = [envs], [noises], [rngs], [seeds]
    n = len(envs)
    obs, infos = [None] * n, [None] * n
    eps: list = [None] * n
    for i, env in enumerate(envs):
        obs[i], infos[i] = env.reset(seed=int(seeds[i]))
    while True:
        for i in range(n):
            if eps[i] is None:
                noises[i].reset()
                yield "start", obs[i], i
                eps[i] = Episode(trajectory=None).start(infos[i])
        todo, actions = [], []
        for i in range(n):
            step = claim()
            if step is None:
                break
            todo.append(i)
            a = rngs[i].uniform(-1, 1, 2) if step < warmup else np.clip(act(obs[i]) + noises[i](step), -1, 1)
            actions.append(a)
        if not todo:
            return
        results = [envs[todo[0]].step(actions[0])] if len(todo) == 1 else step_many([envs[i] for i in todo], actions)
        for i, a, (o, r, term, trunc, info) in zip(todo, actions, results):
            obs[i], infos[i] = o, info
            eps[i].step(r, term, info)
            yield "step", (a.astype(np.float32), float(r), o, bool(term), bool(trunc)), i
            if term or trunc:
                yield "episode", eps[i], i
                eps[i] = None
                obs[i], infos[i] = envs[i].reset()
        if len(todo) < n:
            return


class OUNoise:
    """Ornstein-Uhlenbeck noise x += theta (0 - x) dt + sigma sqrt(dt) N(0, 1); reset every episode."""

    def __init__(self, cfg, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng
        self.x = np.zeros(2)

    def reset(self):
        self.x = np.zeros(2)

    def __call__(self, step: int) -> np.ndarray:
        c = self.cfg
        self.x = self.x + c.ou_theta * (-self.x) * c.ou_dt + c.ou_sigma * math.sqrt(c.ou_dt) * self.rng.standard_normal(2)
        return self.x


class GaussianNoise:
    """[decaying-noise] N(0, sigma^2), sigma decaying linearly from noise_sigma to noise_sigma_end."""

    def __init__(self, cfg, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng

    def reset(self):
        pass

    def sigma(self, step: int) -> float:
        c = self.cfg
        f = min(1.0, step / c.noise_decay_steps)
        return c.noise_sigma + f * (c.noise_sigma_end - c.noise_sigma)

    def __call__(self, step: int) -> np.ndarray:
        return self.sigma(step) * self.rng.standard_normal(2)


def make_noise(cfg, rng: np.random.Generator):
    return OUNoise(cfg, rng) if cfg.noise == "ou" else GaussianNoise(cfg, rng)


def _newest_frame(obs: dict) -> dict:
    return {"image": obs["image"][..., -3:].copy(), "joints": obs["joints"]}


def _actor_main(make_env, slot, env_seed, cfg, actor_kwargs, shared, counter, stop, q, warmup, noise_seq):
    torch.set_num_threads(1)
    env = make_env()
    actor = Actor(**actor_kwargs).to(memory_format=conv_memory_format("cpu"))  # as the learner's
    version = -1
    rng = np.random.default_rng(noise_seq)

    def act(obs):
        nonlocal version
        if shared["version"].value != version:
            with shared["lock"]:
                actor.load_state_dict({k: v.clone() for k, v in shared["params"].items()})
                version = shared["version"].value
        with torch.no_grad():
            return actor(to_tensor_images(obs["image"][None], "cpu"),
                         torch.from_numpy(obs["joints"][None]))[0].numpy().astype(np.float64)

    def claim():
        """The next global step, once the learner allows it; None once this actor is stopped."""
        taken, allowed = counter
        while True:
            if stop.is_set():
                return None
            with taken.get_lock():
                if taken.value < allowed.value:
                    taken.value += 1
                    return taken.value - 1
            time.sleep(0.0005)

    try:
        for kind, payload, _ in serial_rollouts(env, act, make_noise(cfg, rng), rng, warmup, env_seed, claim):
            if kind == "start":  # the replay stores the newest frame of a stack only
                payload = _newest_frame(payload)
            elif kind == "step":
                a, r, o, te, tr = payload
                payload = (a, r, _newest_frame(o), te, tr)
            q.put((kind, payload, slot))
    finally:
        env.close()
        q.put(("exit", None, slot))


class ActorProcess:
    """Experience from ``actors`` actor processes: iterate for events; call ``stepped(step)`` after
    handling each step event (and the updates owed for it), which publishes the learner's actor and
    lets the actors run on, or stops them once ``steps`` are taken or the ``deadline``
    (``time.monotonic()``) passed."""

    def __init__(self, make_env: Callable, cfg, agent, steps: int, warmup: int, env_seed: int, seed: int,
                 deadline: float, episodes_per_process: int | None = None, actors: int = 1):
        from berrydata.pool import PLANTS_PER_PROCESS

        self.make_env, self.cfg, self.agent = make_env, cfg, agent
        self.steps, self.warmup, self.env_seed, self.seed, self.deadline = steps, warmup, env_seed, seed, deadline
        self.actors = int(actors)
        self.episodes_per_process = episodes_per_process or PLANTS_PER_PROCESS
        self.ctx = mp.get_context("spawn")
        self.actor_kwargs = agent.actor_kwargs()
        params = {k: v.detach().clone().cpu().share_memory_() for k, v in agent.actor.state_dict().items()}
        self.shared = {"params": params, "lock": self.ctx.Lock(), "version": self.ctx.Value("l", 0)}
        self.taken = self.ctx.Value("l", 0)  # global steps claimed by the actors
        self.allowed = self.ctx.Value("l", 0, lock=False)  # the claims allowed so far
        self.stops = [self.ctx.Event() for _ in range(self.actors)]
        self._finished = False

    def _running(self, step: int) -> bool:
        return step < self.steps and time.monotonic() < self.deadline

    def _stop_all(self) -> None:
        """No more steps: every actor stops and none is restarted."""
        self._finished = True
        for e in self.stops:
            e.set()
        self.allowed.value = 0

    def _allow(self, step: int) -> None:
        self.allowed.value = min(self.steps, max(self.warmup, step) + self.cfg.max_lag)

    def _start(self, slot: int, generation: int, q):
        env_seed, seq = actor_seeds(self.seed, self.env_seed, slot, generation)
        self.stops[slot].clear()
        proc = self.ctx.Process(target=_actor_main, daemon=True, args=(
            self.make_env, slot, env_seed, self.cfg, self.actor_kwargs, self.shared, (self.taken, self.allowed),
            self.stops[slot], q, self.warmup, int(seq.generate_state(1)[0])))
        proc.start()
        return proc

    def events(self, step0: int) -> Iterator[tuple]:
        step = step0
        with self.taken.get_lock():
            self.taken.value = step0
        self._allow(step)
        if not self._running(step):
            return
        q = self.ctx.Queue(maxsize=4 * self.cfg.max_lag + 4 * self.actors)
        procs = {i: self._start(i, 0, q) for i in range(self.actors)}
        generation = {i: 1 for i in procs}
        episodes_here = {i: 0 for i in procs}
        try:
            while procs:
                try:
                    kind, payload, slot = q.get(timeout=1.0)
                except queue_mod.Empty:
                    dead = [i for i, p in procs.items() if not p.is_alive() and p.exitcode not in (0, None)]
                    if dead:
                        raise RuntimeError(f"actor process {dead[0]} died (exit code {procs[dead[0]].exitcode})") from None
                    continue
                if kind == "exit":
                    procs.pop(slot).join(timeout=10)
                    # episodes cut short by the recycle are not reported; the replay starts their successor afresh
                    if self._running(step) and not self._finished:
                        procs[slot] = self._start(slot, generation[slot], q)
                        generation[slot] += 1
                        episodes_here[slot] = 0
                    continue
                if kind == "step":
                    step += 1
                yield kind, payload, slot
                if kind == "episode":
                    episodes_here[slot] += 1
                    if episodes_here[slot] >= self.episodes_per_process:
                        self.stops[slot].set()  # a new process for the next episodes (the renderer's memory)
        finally:
            self._stop_all()
            for p in procs.values():
                p.join(timeout=10)
                if p.is_alive():
                    p.kill()

    def stepped(self, step: int) -> None:
        with self.shared["lock"]:
            for k, v in self.agent.actor.state_dict().items():
                self.shared["params"][k].copy_(v)
            self.shared["version"].value += 1
        if not self._running(step):
            self._stop_all()
        else:
            self._allow(step)
