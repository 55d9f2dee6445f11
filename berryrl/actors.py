"""Where DDPG's experience comes from: episodes rolled in this process, or in an actor process.

Both sources yield the same events, in the order the learner handles them:

* ``("start", obs)``: an episode starts (its first observation);
* ``("step", (action, reward, next_obs, terminated, truncated))``: one environment step;
* ``("episode", Episode)``: the episode ended (``berryrl.episode``; an episode cut short by the end of
  training is not reported).

Exploration: ``OUNoise`` (the paper's) or ``GaussianNoise`` (decaying), ``make_noise(cfg, rng)``.

``serial_rollouts`` steps the environment in this process between the learner's updates: one process,
deterministic. ``ActorProcess`` runs the policy in a spawned process with its own environment and a
copy of the actor, refreshed from shared memory whenever the learner publishes new weights
(``stepped``); the ratio of updates to environment steps stays exact because the actor may run at most
``cfg.max_lag`` steps ahead of the updates owed for its steps. The actor process is replaced after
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

from .episode import Episode
from .networks import Actor, to_tensor_images

__all__ = ["serial_rollouts", "ActorProcess", "OUNoise", "GaussianNoise", "make_noise"]


def serial_rollouts(env, act: Callable, noise, rng: np.random.Generator, step0: int, warmup: int, seed: int,
                    go: Callable[[int], bool]) -> Iterator[tuple]:
    """Roll episodes, the first reset with ``seed``: actions uniform in [-1, 1] during the first ``warmup``
    steps, then ``act(obs)`` plus ``noise(step)``, clipped. Before each step, ``go(step)`` False ends."""
    step = step0
    obs, info = env.reset(seed=seed)
    while True:
        noise.reset()
        yield "start", obs
        ep, done = Episode(trajectory=None).start(info), False
        while not done:
            if not go(step):
                return
            a = rng.uniform(-1, 1, 2) if step < warmup else np.clip(act(obs) + noise(step), -1, 1)
            obs, r, term, trunc, info = env.step(a)
            step += 1
            ep.step(r, term, info)
            yield "step", (a.astype(np.float32), float(r), obs, bool(term), bool(trunc))
            done = term or trunc
        yield "episode", ep
        obs, info = env.reset()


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


def _actor_main(make_env, env_seed, cfg, actor_kwargs, shared, allowed, stop, q, step0, warmup, noise_seed):
    torch.set_num_threads(1)
    env = make_env()
    actor = Actor(**actor_kwargs)
    version = -1
    rng = np.random.default_rng(noise_seed)

    def act(obs):
        nonlocal version
        if shared["version"].value != version:
            with shared["lock"]:
                actor.load_state_dict({k: v.clone() for k, v in shared["params"].items()})
                version = shared["version"].value
        with torch.no_grad():
            return actor(to_tensor_images(obs["image"][None], "cpu"),
                         torch.from_numpy(obs["joints"][None]))[0].numpy().astype(np.float64)

    def go(step):
        while step >= allowed.value:
            if stop.is_set():
                return False
            time.sleep(0.0005)
        return not stop.is_set()

    try:
        for kind, payload in serial_rollouts(env, act, make_noise(cfg, rng), rng, step0, warmup, env_seed, go):
            if kind == "start":  # the replay stores the newest frame of a stack only
                payload = _newest_frame(payload)
            elif kind == "step":
                a, r, o, te, tr = payload
                payload = (a, r, _newest_frame(o), te, tr)
            q.put((kind, payload))
    finally:
        env.close()
        q.put(("exit", None))


class ActorProcess:
    """Experience from an actor process: iterate for events; call ``stepped(step)`` after handling each
    step event (and the updates owed for it), which publishes the learner's actor and lets the actor
    run on, or stops it once ``steps`` are taken or the ``deadline`` (``time.monotonic()``) passed."""

    def __init__(self, make_env: Callable, cfg, agent, steps: int, warmup: int, env_seed: int, seed: int,
                 deadline: float, episodes_per_process: int | None = None):
        from berrydata.pool import PLANTS_PER_PROCESS

        self.make_env, self.cfg, self.agent = make_env, cfg, agent
        self.steps, self.warmup, self.env_seed, self.seed, self.deadline = steps, warmup, env_seed, seed, deadline
        self.episodes_per_process = episodes_per_process or PLANTS_PER_PROCESS
        self.ctx = mp.get_context("spawn")
        img_shape = agent.image_shape
        self.actor_kwargs = dict(channels=img_shape[2], size=img_shape[0], joints_dim=agent.joints_dim,
                                 hidden=cfg.hidden, filters=cfg.filters, convs=cfg.convs)
        params = {k: v.detach().clone().cpu().share_memory_() for k, v in agent.actor.state_dict().items()}
        self.shared = {"params": params, "lock": self.ctx.Lock(), "version": self.ctx.Value("l", 0)}
        self.allowed = self.ctx.Value("l", min(steps, warmup + cfg.max_lag))
        self.stop = self.ctx.Event()

    def _running(self, step: int) -> bool:
        return step < self.steps and time.monotonic() < self.deadline

    def events(self, step0: int) -> Iterator[tuple]:
        step, generation, cfg = step0, 0, self.cfg
        while self._running(step):
            q = self.ctx.Queue(maxsize=4 * cfg.max_lag)
            self.stop.clear()
            proc = self.ctx.Process(target=_actor_main, daemon=True, args=(
                self.make_env, self.env_seed + 7919 * generation, cfg, self.actor_kwargs, self.shared, self.allowed,
                self.stop, q, step, self.warmup,
                int(np.random.SeedSequence([self.seed, 7, generation]).generate_state(1)[0])))
            proc.start()
            generation += 1
            episodes_here = 0
            try:
                while True:
                    try:
                        kind, payload = q.get(timeout=1.0)
                    except queue_mod.Empty:
                        if not proc.is_alive():
                            raise RuntimeError("the actor process died") from None
                        continue
                    if kind == "exit":
                        break
                    if kind == "step":
                        step += 1
                    yield kind, payload
                    if kind == "episode":
                        episodes_here += 1
                        if episodes_here >= self.episodes_per_process or step >= self.steps:
                            self.stop.set()  # a new process for the next episodes (the renderer's memory)
            finally:
                if proc.is_alive():
                    self.stop.set()
                    self.allowed.value = 0
                proc.join(timeout=10)
                if proc.is_alive():
                    proc.kill()
            # episodes cut short by the recycle are not reported; the replay starts their successor afresh
            self.allowed.value = min(self.steps, max(self.warmup, step) + cfg.max_lag)

    def stepped(self, step: int) -> None:
        with self.shared["lock"]:
            for k, v in self.agent.actor.state_dict().items():
                self.shared["params"][k].copy_(v)
            self.shared["version"].value += 1
        cfg = self.cfg
        self.allowed.value = min(self.steps, max(self.warmup, step) + cfg.max_lag) if not self.stop.is_set() else 0
        if not self._running(step):
            self.stop.set()
            self.allowed.value = 0
