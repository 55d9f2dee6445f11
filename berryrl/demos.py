"""Planner demonstrations: ways to a first reward on training plants, as transitions a
DDPG learner can imitate (DDPGfD: Vecerik et al. 2017; Nair et al. 2018, "Overcoming exploration in
reinforcement learning with demonstrations").

On a training plant, ``planners.shortest_first_reward`` finds the nearest rewarded pose from j0 (an
omniscient planner over the environment's own reward oracle, on a grid of spacing
action_bound / ``grid``). The demonstration walks the straight line there in the planner's k steps
(action ``(pose - j0) / (k * action_bound)`` each step, inside [-1, 1] by the planner's Chebyshev
ring) and then stands still ``stay`` steps: it shows both halves of the paper's metric, the aimed
search and staying on a rewarded view. Its rewards, terminations and observations are the
environment's, stepped for real (nothing is relabelled). Plants with no rewarded pose within
``max_steps`` give no demonstration.

Two planners (``plan_or_load(planner=...)``, ``berryrl train --demo-planner``):

- ``"nearest"`` (above): each plant's own shortest way. Omniscient: where it goes depends on where
  that plant's reward lies, which the observation need not show, so an actor cloning it averages
  directions it cannot tell apart.
- ``"path"``: reward maps of the demonstration plants (``planners.reward_map``), then the one search
  path that reaches their first rewards soonest on average (``search_path``), walked on every plant
  as an observable policy (``path_demonstration``: stand on a rewarded view, else the path's next
  move). What it does depends only on the pose and the confidence, so an actor can reproduce it.

Demonstration plants are training plants (ids in ``[0, EVAL_PLANT_BASE)``) drawn from
``SeedSequence([seed, 11])``: never evaluation or validation plants.

``Demonstration``: the start observation and a list of (action, reward, next_obs, terminated,
truncated), exactly what ``replay.Replay.start_episode`` / ``add`` take. ``save`` / ``load`` keep them in
one ``.npz`` (uint8 frames), so a resumed run does not plan again.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from berrydata import pool
from berrydata.atomic import atomic_open

from .env import EVAL_PLANT_BASE
from .episode import Episode
from .errors import RLError
from .planners import PATH_BEAM, PATH_MISS_COST, PATH_STEPS, reward_map, search_path, shortest_first_reward

__all__ = ["Demonstration", "demonstration_plants", "plan_demonstration", "collect_demonstrations", "save", "load",
           "plan_or_load", "planned_env_options", "saved_search_path",
           "path_demonstration", "collect_path_demonstrations", "PLANNERS", "DEMO_FORMAT", "DEMO_SHARE", "DEMO_BC_WEIGHT", "PLAN_MAX_STEPS", "PLAN_GRID", "STAY_STEPS"]

DEMO_FORMAT = "berryrl-demos-2"  # 2: JSON meta, first rewards kept
PLAN_MAX_STEPS = 8  # 584 of 600 training plants have a first reward within 8 steps (measured); farther ones cost many probes
PLAN_GRID = 1  # probes at the action bound: 4x fewer than grid 2, the same k on all 10 plants compared
STAY_STEPS = 2
DEMO_SHARE = 0.25  # the share of each batch drawn from demonstrations when they are used (ddpg.demo_share)
DEMO_BC_WEIGHT = 0.4  # the weight of their Q-filtered behaviour cloning (ddpg.bc_weight; TD3+BC's alpha)
PATH_RADIUS = 10  # reward maps for the search path: j0 +- 10 action bounds in theta, up to +10 in phi (21 x 13 probes)


@dataclass
class Demonstration:
    plant_id: int
    seed: int
    start: dict  # the reset observation {"image": (H, W, 3k) uint8, "joints": (D,) float32}
    steps: list = field(default_factory=list)  # [(action (2,) float32, reward, next_obs, terminated, truncated)]
    first_reward: int = -1  # the step (1-based) of the first rewarded step (``berryrl.episode``), -1 if none

    def record(self, ep: Episode, action, obs: dict, reward: float, terminated: bool, truncated: bool,
               info: dict) -> None:
        """Append one environment step, and follow the first reward through ``ep``."""
        ep.step(reward, terminated, info)
        self.first_reward = ep.first_reward
        self.steps.append((action, float(reward), {"image": obs["image"].copy(), "joints": obs["joints"].copy()},
                           bool(terminated), bool(truncated)))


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
    ep = Episode(trajectory=None).start(info)
    for t in range(k + stay):
        act = a if t < k else np.zeros(2, np.float32)
        obs, r, term, trunc, info = env.step(act)
        demo.record(ep, act, obs, r, term, trunc, info)
        if term or trunc:
            break
    if demo.first_reward < 0:  # a reward region narrower than the straight line's landing
        return None
    return demo


def path_demonstration(env, plant_id: int, seed: int, path: list, stay: int = STAY_STEPS) -> Demonstration:
    """``path`` (``search_path``) walked on ``plant_id`` (reset with ``seed``) as an observable policy:
    stand while the current view is rewarded (the confidence in the observation), else the next move
    of the path; ``stay`` standing steps after the first reward end it, and so does the path's end.
    What it does depends only on the pose and the confidence, both in the observation."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options={"plant_id": plant_id})
    demo = Demonstration(plant_id, seed, {"image": obs["image"].copy(), "joints": obs["joints"].copy()})
    ep = Episode(trajectory=None).start(info)
    k = 0  # path moves made
    p_thresh = base.config.p_thresh
    while ((demo.first_reward < 0 or len(demo.steps) - demo.first_reward < stay)
           and (k < len(path) - 1 or info["confidence"] >= p_thresh)):
        if info["confidence"] >= p_thresh:
            act = np.zeros(2, np.float32)
        else:
            act = np.array(path[k + 1], np.float32) - np.array(path[k], np.float32)
            k += 1
        obs, r, term, trunc, info = env.step(act)
        demo.record(ep, act, obs, r, term, trunc, info)
        if term or trunc:
            break
    return demo


def _apply(env, job):
    fn, call = job
    return fn(env, *call)


def _run(make_env: Callable, fn: Callable, calls: list, workers: int, desc: str | None) -> list:
    """``fn(env, *call)`` for every call, in order, in one environment per worker process
    (``berrydata.pool``: replaced after its share of plants); a tqdm bar named ``desc`` when given."""
    bar = None
    if desc:
        from tqdm import tqdm

        bar = tqdm(total=len(calls), unit="plant", desc=desc, dynamic_ncols=True)
    out = []
    for d in pool.imap(make_env, (), _apply, [(fn, c) for c in calls], workers, ordered=True, start="spawn"):
        out.append(d)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return out


def collect_demonstrations(make_env: Callable, n_plants: int, seed: int = 0, max_steps: int = PLAN_MAX_STEPS,
                           grid: int = PLAN_GRID, stay: int = STAY_STEPS, workers: int = 1, progress: bool = False) -> list[Demonstration]:
    """Plan on ``n_plants`` training plants (``demonstration_plants(seed, n_plants)``, reset with seed
    ``seed + i``); returns the demonstrations found, in plant order, whatever ``workers``."""
    plants = demonstration_plants(seed, n_plants)
    calls = [(p, seed + i, max_steps, grid, stay) for i, p in enumerate(plants)]
    out = _run(make_env, plan_demonstration, calls, workers, "planning demonstrations" if progress else None)
    return [d for d in out if d is not None]


def collect_path_demonstrations(make_env: Callable, n_plants: int, seed: int = 0, workers: int = 1,
                                progress: bool = False, miss_cost: float = PATH_MISS_COST
                                ) -> tuple[list[Demonstration], list[tuple[int, int]]]:
    """The "path" planner: reward maps (``planners.reward_map``, radius PATH_RADIUS) of ``n_plants``
    training plants (``demonstration_plants(seed, n_plants)``, reset with seed ``seed + i``), the one
    search path that is best on them on average (``search_path`` with ``miss_cost``: lower favours
    the plants rewarded near the start over reaching more plants), and that path walked on each of
    those plants (``path_demonstration``). Returns (demonstrations, path)."""
    plants = demonstration_plants(seed, n_plants)
    maps = _run(make_env, reward_map, [(p, PATH_RADIUS, seed + i) for i, p in enumerate(plants)], workers,
                "reward maps" if progress else None)
    path = search_path(np.stack([m for m, _ in maps]), maps[0][1], miss_cost=miss_cost)
    demos = _run(make_env, path_demonstration, [(p, seed + i, path) for i, p in enumerate(plants)], workers,
                 "path demonstrations" if progress else None)
    return demos, path


def save(path, demos: list[Demonstration], meta: dict | None = None, search: list | None = None) -> None:
    """One ``.npz``: frames (N, H, W, C) uint8 and joints of every observation, per step its action,
    reward, flags, each demonstration's first reward (and the "path" planner's ``search`` path); ``meta``
    as JSON. Written atomically (``berrydata.atomic``): a partial file is never taken for a whole one."""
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
    with atomic_open(path) as f:
        np.savez_compressed(f, format=np.array(DEMO_FORMAT), meta=np.array(_meta_json(meta)),
                            images=np.asarray(images, np.uint8), joints=np.asarray(joints, np.float32),
                            starts=np.asarray(starts, np.int64), lengths=np.asarray(lengths, np.int64),
                            actions=np.asarray(acts, np.float32).reshape(-1, 2), rewards=np.asarray(rews, np.float64),
                            terminated=np.asarray(terms, bool), truncated=np.asarray(truncs, bool),
                            plant_id=np.asarray(plant, np.int64), seed=np.asarray(seeds, np.int64),
                            first_reward=np.asarray([d.first_reward for d in demos], np.int64),
                            search_path=np.asarray(search or [], np.int64).reshape(-1, 2))


def _meta_json(meta: dict | None) -> str:
    return json.dumps(meta or {}, sort_keys=True)


def _read(path, keys=None) -> dict:
    """The arrays ``keys`` (all when None) of a demonstrations file, after its format check: RLError,
    in one line, on a file that is not one. Only the arrays asked for are decompressed."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            z = {k: f[k] for k in (f.files if keys is None else [k for k in ("format", *keys) if k in f.files])}
        fmt = str(z["format"])
    except (OSError, ValueError, KeyError) as e:
        raise RLError(f"{path} is not a demonstrations file ({e})") from None
    if fmt != DEMO_FORMAT:
        raise RLError(f"{path} is a {fmt!r} file, expected {DEMO_FORMAT!r}")
    return z


def load(path, meta: dict | None = None) -> list[Demonstration]:
    """Demonstrations saved by ``save``; with ``meta``, RLError unless they were saved with the same."""
    z = _read(path)  # every array once: each access of an NpzFile would decompress again
    if meta is not None and str(z["meta"]) != _meta_json(meta):
        raise RLError(f"{path} was planned with other settings ({z['meta']}); delete it to plan again")
    images, joints = z["images"], z["joints"]
    demos, s = [], 0
    for start, n, p, sd, fr in zip(z["starts"], z["lengths"], z["plant_id"], z["seed"], z["first_reward"]):
        obs = lambda i: {"image": images[i], "joints": joints[i]}  # noqa: E731
        d = Demonstration(int(p), int(sd), obs(start), first_reward=int(fr))
        for i in range(int(n)):
            d.steps.append((z["actions"][s + i], float(z["rewards"][s + i]), obs(start + 1 + i),
                            bool(z["terminated"][s + i]), bool(z["truncated"][s + i])))
        s += int(n)
        demos.append(d)
    return demos


def _meta(n_plants: int, seed: int, env_options: dict, planner: str = "nearest",
          miss_cost: float = PATH_MISS_COST) -> dict:
    """What a demonstrations file was planned with: plants, seed, planner, and "env.<name>" options."""
    if planner == "path":
        plan = {"planner": "path", "radius": PATH_RADIUS, "path_steps": PATH_STEPS, "beam": PATH_BEAM,
                "miss_cost": float(miss_cost)}
    else:  # the first planner's files carry no "planner" key
        plan = {"max_steps": PLAN_MAX_STEPS, "grid": PLAN_GRID}
    return {"plants": n_plants, "seed": seed, **plan, "stay": STAY_STEPS,
            **{f"env.{k}": v for k, v in env_options.items()}}


def planned_env_options(path) -> dict:
    """The environment options (oracle included) a ``plan_or_load`` file was planned in."""
    meta = json.loads(str(_read(path, ["meta"])["meta"]))
    return {k[4:]: v for k, v in meta.items() if k.startswith("env.")}


def saved_search_path(path) -> list[tuple[int, int]]:
    """The "path" planner's search path kept in a demonstrations file ([] for the "nearest" planner)."""
    sp = _read(path, ["search_path"]).get("search_path", np.zeros((0, 2), np.int64))
    return [(int(i), int(j)) for i, j in sp]


PLANNERS = ("nearest", "path")


def plan_or_load(path, make_env: Callable, n_plants: int, env_options: dict, seed: int = 0, workers: int = 1,
                 progress: bool = False, planner: str = "nearest", miss_cost: float | None = None
                 ) -> list[Demonstration]:
    """The demonstrations cached at ``path`` when they were planned with the same plants, seed,
    planner (and ``miss_cost``) and environment options; otherwise planned now and saved. ``planner``:
    "nearest" (``collect_demonstrations``: each plant's own shortest way, omniscient) or "path"
    (``collect_path_demonstrations``: one search path for all plants, learned from their reward maps,
    ``miss_cost`` default PATH_MISS_COST)."""
    if planner not in PLANNERS:
        raise RLError(f"unknown demonstration planner {planner!r} (choose from {', '.join(PLANNERS)})")
    if miss_cost is not None and planner != "path":
        raise RLError("a miss cost is the path planner's (planner='path')")
    miss_cost = PATH_MISS_COST if miss_cost is None else float(miss_cost)
    if not (miss_cost > 0 and math.isfinite(miss_cost)):
        raise RLError(f"the path planner's miss cost must be a positive number, got {miss_cost}")
    meta = _meta(n_plants, seed, env_options, planner, miss_cost)
    if Path(path).exists():
        return load(path, meta)
    search = None
    if planner == "path":
        demos, search = collect_path_demonstrations(make_env, n_plants, seed, workers=workers, progress=progress,
                                                    miss_cost=miss_cost)
    else:
        demos = collect_demonstrations(make_env, n_plants, seed, workers=workers, progress=progress)
    save(path, demos, meta, search)
    return demos
