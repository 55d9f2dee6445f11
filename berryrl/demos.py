"""Planner demonstrations: the shortest way to a first reward on training plants, as transitions a
DDPG learner can imitate (DDPGfD: Vecerik et al. 2017; Nair et al. 2018, "Overcoming exploration in
reinforcement learning with demonstrations").

On a training plant, ``evaluate.shortest_first_reward`` finds the nearest rewarded pose from j0 (an
omniscient planner over the environment's own reward oracle, on a grid of spacing
action_bound / ``grid``). The demonstration walks the straight line there in the planner's k steps
(action ``(pose - j0) / (k * action_bound)`` each step, inside [-1, 1] by the planner's Chebyshev
ring) and then stands still ``stay`` steps: it shows both halves of the paper's metric, the aimed
search and staying on a rewarded view. Its rewards, terminations and observations are the
environment's, stepped for real (nothing is relabelled). Plants with no rewarded pose within
``max_steps`` give no demonstration.

Demonstration plants are training plants (ids in ``[0, EVAL_PLANT_BASE)``) drawn from
``SeedSequence([seed, 11])``: never evaluation or validation plants.

``Demonstration``: the start observation and a list of (action, reward, next_obs, terminated,
truncated), exactly what ``ddpg.Replay.start_episode`` / ``add`` take. ``save`` / ``load`` keep them in
one ``.npz`` (uint8 frames), so a resumed run does not plan again.
"""

from __future__ import annotations

import ast
import multiprocessing as mp
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .env import EVAL_PLANT_BASE
from .errors import RLError
from .evaluate import shortest_first_reward

__all__ = ["Demonstration", "demonstration_plants", "plan_demonstration", "collect_demonstrations", "save", "load",
           "plan_or_load", "planned_env_options", "DEMO_FORMAT", "PLAN_MAX_STEPS", "PLAN_GRID", "STAY_STEPS"]

DEMO_FORMAT = "berryrl-demos-1"
PLAN_MAX_STEPS = 8  # 584 of 600 training plants have a first reward within 8 steps (measured); farther ones cost many probes
PLAN_GRID = 1  # probes at the action bound: 4x fewer than grid 2, the same k on all 10 plants compared
STAY_STEPS = 2


@dataclass
class Demonstration:
    plant_id: int
    seed: int
    start: dict  # the reset observation {"image": (H, W, 3k) uint8, "joints": (D,) float32}
    steps: list = field(default_factory=list)  # [(action (2,) float32, reward, next_obs, terminated, truncated)]

    @property
    def first_reward(self) -> int:
        """The step (1-based) of the first positive reward."""
        return next(i + 1 for i, s in enumerate(self.steps) if s[1] > 0)


def demonstration_plants(seed: int, n: int) -> list[int]:
    """``n`` training plant ids (in ``[0, EVAL_PLANT_BASE)``), reproducible from ``seed``."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    return [int(p) for p in rng.integers(0, EVAL_PLANT_BASE, n)]


def plan_demonstration(env, plant_id: int, seed: int, max_steps: int = PLAN_MAX_STEPS,
                       grid: int = PLAN_GRID, stay: int = STAY_STEPS) -> Demonstration | None:
    """The planner's way to the first reward on ``plant_id`` (reset with ``seed``), then ``stay``
    standing steps; None when no pose within ``max_steps`` steps is rewarded."""
    base = env.unwrapped
    k, th, ph, _ = shortest_first_reward(env, plant_id, max_steps, grid, seed)
    if k < 0:
        return None
    obs, info = env.reset(seed=seed, options={"plant_id": plant_id})
    bound = base.config.action_bound
    a = np.clip(np.array([th - info["theta"], ph - info["phi"]]) / (k * bound), -1.0, 1.0).astype(np.float32)
    demo = Demonstration(plant_id, seed, {"image": obs["image"].copy(), "joints": obs["joints"].copy()})
    for t in range(k + stay):
        act = a if t < k else np.zeros(2, np.float32)
        obs, r, term, trunc, info = env.step(act)
        demo.steps.append((act, float(r), {"image": obs["image"].copy(), "joints": obs["joints"].copy()},
                           bool(term), bool(trunc)))
        if term or trunc:
            break
    if not any(s[1] > 0 for s in demo.steps):  # a reward region narrower than the straight line's landing
        return None
    return demo


def _worker(args):
    make_env, plant_id, seed, max_steps, grid, stay = args
    env = _worker.env = getattr(_worker, "env", None) or make_env()
    return plan_demonstration(env, plant_id, seed, max_steps, grid, stay)


def collect_demonstrations(make_env: Callable, n_plants: int, seed: int = 0, max_steps: int = PLAN_MAX_STEPS,
                           grid: int = PLAN_GRID, stay: int = STAY_STEPS, workers: int = 1, progress: bool = False) -> list[Demonstration]:
    """Plan on ``n_plants`` training plants (``demonstration_plants(seed, n_plants)``, reset with seed
    ``seed + i``); returns the demonstrations found, in plant order, whatever ``workers``."""
    plants = demonstration_plants(seed, n_plants)
    tasks = [(make_env, p, seed + i, max_steps, grid, stay) for i, p in enumerate(plants)]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="plant", desc="planning demonstrations", dynamic_ncols=True)
    out = []
    if workers <= 1:
        env = make_env()
        try:
            for t in tasks:
                out.append(plan_demonstration(env, *t[1:]))
                if bar is not None:
                    bar.update(1)
        finally:
            env.close()
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for d in pool.imap(_worker, tasks):
                out.append(d)
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    return [d for d in out if d is not None]


def save(path, demos: list[Demonstration], meta: dict | None = None) -> None:
    """One ``.npz``: frames (N, H, W, C) uint8 and joints of every observation, per step its action,
    reward, flags; written to a temporary name first, so a partial file is never taken for a whole one."""
    path = Path(path)
    images, joints, starts, acts, rews, terms, truncs, plant, seeds = [], [], [], [], [], [], [], [], []
    for d in demos:
        starts.append(len(images))
        images.append(d.start["image"])
        joints.append(d.start["joints"])
        for a, r, o, te, tr in d.steps:
            images.append(o["image"])
            joints.append(o["joints"])
            acts.append(a)
            rews.append(r)
            terms.append(te)
            truncs.append(tr)
        plant.append(d.plant_id)
        seeds.append(d.seed)
    lengths = [len(d.steps) for d in demos]
    tmp = path.with_name(path.name + ".part.npz")
    np.savez_compressed(tmp, format=np.array(DEMO_FORMAT), meta=np.array(repr(sorted((meta or {}).items()))),
                        images=np.asarray(images, np.uint8), joints=np.asarray(joints, np.float32),
                        starts=np.asarray(starts, np.int64), lengths=np.asarray(lengths, np.int64),
                        actions=np.asarray(acts, np.float32).reshape(-1, 2), rewards=np.asarray(rews, np.float64),
                        terminated=np.asarray(terms, bool), truncated=np.asarray(truncs, bool),
                        plant_id=np.asarray(plant, np.int64), seed=np.asarray(seeds, np.int64))
    tmp.replace(path)


def load(path, meta: dict | None = None) -> list[Demonstration]:
    """Demonstrations saved by ``save``; with ``meta``, RLError unless they were saved with the same."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            z = {k: f[k] for k in f.files}  # each access of an NpzFile would decompress again
        fmt = str(z["format"])
    except (OSError, ValueError, KeyError) as e:
        raise RLError(f"{path} is not a demonstrations file ({e})") from None
    if fmt != DEMO_FORMAT:
        raise RLError(f"{path} is a {fmt!r} file, expected {DEMO_FORMAT!r}")
    if meta is not None and str(z["meta"]) != repr(sorted(meta.items())):
        raise RLError(f"{path} was planned with other settings ({z['meta']}); delete it to plan again")
    images, joints = z["images"], z["joints"]
    demos, s = [], 0
    for start, n, p, sd in zip(z["starts"], z["lengths"], z["plant_id"], z["seed"]):
        obs = lambda i: {"image": images[i], "joints": joints[i]}  # noqa: E731
        d = Demonstration(int(p), int(sd), obs(start))
        for i in range(int(n)):
            d.steps.append((z["actions"][s + i], float(z["rewards"][s + i]), obs(start + 1 + i),
                            bool(z["terminated"][s + i]), bool(z["truncated"][s + i])))
        s += int(n)
        demos.append(d)
    return demos


def _meta(n_plants: int, seed: int, env_options: dict) -> dict:
    """What a demonstrations file was planned with: plants, seed, planner, and "env.<name>" options."""
    return {"plants": n_plants, "seed": seed, "max_steps": PLAN_MAX_STEPS, "grid": PLAN_GRID, "stay": STAY_STEPS,
            **{f"env.{k}": v for k, v in env_options.items()}}


def planned_env_options(path) -> dict:
    """The environment options (oracle included) a ``plan_or_load`` file was planned in."""
    load(path)  # the format check, one line on a bad file
    with np.load(path, allow_pickle=False) as f:
        meta = dict(ast.literal_eval(str(f["meta"])))  # save writes repr(sorted(items))
    return {k[4:]: v for k, v in meta.items() if k.startswith("env.")}


def plan_or_load(path, make_env: Callable, n_plants: int, env_options: dict, seed: int = 0, workers: int = 1,
                 progress: bool = False) -> list[Demonstration]:
    """The demonstrations cached at ``path`` when they were planned with the same plants, seed,
    planner and environment options; otherwise planned now (``collect_demonstrations``) and saved."""
    meta = _meta(n_plants, seed, env_options)
    if Path(path).exists():
        return load(path, meta)
    demos = collect_demonstrations(make_env, n_plants, seed, workers=workers, progress=progress)
    save(path, demos, meta)
    return demos
