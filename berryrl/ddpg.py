"""A light DDPG for the viewpoint environment, readable top to bottom (after CleanRL's ddpg_continuous_action).

1. ``DDPGConfig`` (``berryrl.agent``): every hyperparameter, with two presets of DDPG's numbers:

   * ``paper``: Sather & Zhang / Lillicrap et al. Actor and critic each have five 3x3, 32-filter,
     stride-2 convolutions and two 200-unit fully connected layers; the critic takes the action at its
     first fully connected layer; linear Q output; Lillicrap initialisation (fan-in uniform, last layer
     U(+-3e-4)); Adam 1e-4 (actor) / 1e-3 (critic) with the critic's L2 weight decay 1e-2 (the original
     forgot to add it: fixed); tau 1e-3; batch 16; gamma 0.99; OU noise theta 0.15, sigma 0.2, dt = 1
     (the original's dt = 0.01 made its noise almost nil); 10k random warm-up steps; one update per
     environment step (the original's depended on wall-clock time: fixed).
   * ``modern``: what the field learned since, each departure named where it acts:
     [random-shift] image augmentation (DrQ, Kostrikov et al. 2020; pad = size/32 px),
     [n-step] 3-step returns (Rainbow / DrQ-v2), [clipped-double-Q] two Q heads and the minimum in the
     target, with [target-smoothing] clipped noise on the target action (TD3, Fujimoto et al. 2018),
     [decaying-noise] Gaussian exploration noise decaying linearly (DrQ-v2), tau 0.01, batch 32,
     [shared-encoder] the actor reads the critic's convolutional features, detached, instead of
     training its own (DrQ-v2; 2.7x cheaper updates on a CPU), no critic weight decay, 2k warm-up steps.

   Either, optionally: [demonstrations] a share ``demo_share`` of every batch comes from a second,
   fixed replay of planner demonstrations (``berryrl.demos``: the shortest way to a first reward on
   training plants), which the critic learns from like any transition (DDPGfD, Vecerik et al. 2017);
   [behaviour-cloning] with ``bc_weight`` > 0 the actor is also pulled towards the demonstrated
   actions, where the critic rates them above its own (the Q-filter of Nair et al. 2018).

   Both: images are scaled to [0, 1] (the original fed raw 0-255 values); time-limit truncation is
   bootstrapped, termination (a move out of J) is not (the original treated both as terminal).

2. ``Agent`` (``berryrl.agent``, with ``DDPGConfig``): the actor and critic (``berryrl.networks``),
   their targets and optimisers: ``act``, ``update``, ``td_error``, ``state_dict``.
3. ``train``: the loop. Experience comes from ``berryrl.actors`` (this process with ``parallel=False``:
   deterministic; else an actor process, as the paper ran it, with the update ratio still exact), goes
   into ``berryrl.replay.Replay``, is learned from, and is logged by ``berryrl.runlog.RunLog``;
   checkpoints are ``berryrl.checkpoint``'s and hold everything a resumed run needs.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from berrydata.atomic import atomic_write_json
from berrydata.options import default_of

from .actors import ActorProcess, actor_seeds, make_noise, serial_rollouts
from .agent import Agent
from .checkpoint import CheckpointError, check_resumable, load_agent, save_agent
from .config import PRESETS, DDPGConfig, TrainConfig, preset
from .env import PAPER_EPISODE_STEPS
from .errors import RLError
from .replay import Replay
from .runlog import RunLog
from .validation import VALIDATION_ENVS, Validator, validate  # noqa: F401 (ddpg.validate and VALIDATION_ENVS, as before)

__all__ = ["DDPGConfig", "PRESETS", "preset", "Agent", "train", "validate", "run"]


# ---------------------------------------------------------------------------------------------------
# the training loop
# ---------------------------------------------------------------------------------------------------
def _demo_replay(demos: list, img_shape, joints_dim: int, seed: int) -> Replay:
    """[demonstrations] the fixed replay of planner demonstrations."""
    n = sum(len(d.steps) for d in demos)
    rp = Replay(n, (img_shape[0], img_shape[1], 3), joints_dim, img_shape[2] // 3, seed + 1, frame_capacity=n + len(demos))
    for d in demos:
        rp.start_episode(d.start)
        for tr in d.steps:
            rp.add(*tr)
    return rp


def train(make_env: Callable, cfg: DDPGConfig, steps: int, out, seed: int = default_of(TrainConfig, "seed"),
          parallel: bool = True, device="cpu", resume: bool = False,
          checkpoint_every: int = default_of(TrainConfig, "checkpoint_every"), env_options: dict | None = None,
          episodes_per_process: int | None = None, progress: bool = True, max_minutes: float | None = None,
          validate_episodes: int = default_of(TrainConfig, "validate_episodes"), keep_checkpoints: bool = False,
          make_validation_env: Callable | None = None, demos: list | None = None, actors: int = 1,
          run_config=None, budget_used_s: float = 0.0,
          validation_workers: int = default_of(TrainConfig, "validation_workers")) -> dict:
    """Train for ``steps`` environment steps; the run folder ``out`` gets progress.csv, returns.png and
    validation.csv (``RunLog``), agent.pt (latest, every ``checkpoint_every`` steps and at the end) and
    config.json; with ``validate_episodes`` > 0 each checkpoint is also run on that many validation
    plants and the best by mean return is kept as best.pt. ``keep_checkpoints`` also keeps every
    checkpoint as checkpoints/agent-<step>.pt (for a later choice, e.g. ``research.select_snapshot``).
    Validation (``berryrl.validation.Validator``) runs in environments of ``make_validation_env()``
    (default ``make_env``; the CLI gives it the paper's 100-step episodes when training episodes are
    shorter), stepped together, the actor processes waiting meanwhile: with ``validation_workers`` P > 0
    (and at least two validation plants) the plants are dealt into P + 1 shares, run at once here and in
    a ``ValidationPool`` of P processes (started at the first validation, kept to the end), each share in
    ``VALIDATION_ENVS // (P + 1)`` environments with the cores' torch threads divided among them; with
    0, all here in ``VALIDATION_ENVS`` environments on every core. ``demos`` (``berryrl.demos.Demonstration``
    list) fill the fixed demonstration replay that ``cfg.demo_share`` of every batch is drawn from.

    Its defaults are ``berryrl.config.TrainConfig``'s (``run`` trains one of those).
    ``make_env`` is a picklable zero-argument callable returning the environment. ``actors`` environments
    feed the one learner; ``parallel`` runs each in its own actor process (``ActorProcess``, replaced
    every ``episodes_per_process`` episodes), else this process steps them together, one batched
    oracle call for all (deterministic). ``resume``
    continues from ``out/agent.pt`` (networks, optimisers, counters and the log; the replay, which is not
    saved, is refilled without updates by ``min(warmup, 2 batch)`` steps of uniform random actions, then
    learning resumes). ``max_minutes`` stops earlier, cleanly (checkpoint and logs written), when the
    run's wall time reaches it: ``budget_used_s`` seconds of it already spent before this call (e.g.
    planning demonstrations), and a resumed run starts with what its checkpoint had spent (each
    checkpoint records ``budget_used_s``; the time after the last checkpoint of a killed run is not
    counted, as its steps are not kept), so a run stopped and resumed gets its budget once, not twice.
    Returns a summary dict."""
    start = time.monotonic()
    if not (isinstance(actors, int) and actors >= 1):
        raise RLError(f"actors must be an integer >= 1, got {actors!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_env()
    img_shape, joints_dim = env.observation_space["image"].shape, env.observation_space["joints"].shape[0]
    env.close()
    n_demo = int(round(cfg.batch * cfg.demo_share))
    if n_demo and not demos:
        raise RLError(f"ddpg.demo_share is {cfg.demo_share} but no demonstrations were given")
    if demos and not n_demo:
        raise RLError(f"{len(demos)} demonstrations were given but ddpg.demo_share is {cfg.demo_share}: "
                      "no batch would draw from them")
    step0, episode0, warmup, log_state, resumed_s = 0, 0, cfg.warmup, None, 0.0
    if not resume:
        agent = Agent(cfg, img_shape, joints_dim, device, seed)
    else:
        if not (out / "agent.pt").exists():
            raise CheckpointError(f"nothing to resume: {out / 'agent.pt'} does not exist")
        agent, c = load_agent(out / "agent.pt", device)
        check_resumable(out / "agent.pt", c, cfg, env_options, img_shape, joints_dim)
        step0, episode0, log_state = int(c["extra"]["steps"]), int(c["extra"]["episodes"]), c["extra"]["log"]
        warmup = step0 + min(cfg.warmup, 2 * cfg.batch)  # refill the replay (random actions), then learn
        resumed_s = float(c["extra"].get("budget_used_s", 0.0))  # the run's time up to its checkpoint
        budget_used_s += resumed_s
    deadline = math.inf if max_minutes is None else start + 60.0 * max_minutes - budget_used_s
    atomic_write_json(out / "config.json", {"preset": cfg.preset, "ddpg": asdict(cfg), "env": env_options or {},
                                            "steps": steps, "seed": seed, "parallel": parallel, "actors": actors,
                                            **({"train": asdict(run_config)} if run_config is not None else {})},
                      indent=2)
    replay = Replay(min(cfg.buffer, max(steps, 1)), (img_shape[0], img_shape[1], 3), joints_dim, img_shape[2] // 3, seed)
    demo_replay = _demo_replay(demos, img_shape, joints_dim, seed) if n_demo else None
    if steps <= step0 or (resume and time.monotonic() >= deadline):  # nothing left of its steps or its time
        return {"steps": step0, "episodes": episode0}
    log = RunLog(out, log_state)
    t0 = time.perf_counter()
    step, episode, last_ckpt, validated = step0, episode0, step0, None
    base_updates = agent.updates
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, initial=step0, unit="step", dynamic_ncols=True)

    def learn_until(step):
        """The updates owed for ``step`` environment steps: updates_per_step per step after the warm-up."""
        if replay.size < cfg.batch:
            return
        target = base_updates + max(0, int((step - warmup) * cfg.updates_per_step))
        while agent.updates < target:
            b = replay.sample(cfg.batch - n_demo, cfg.n_step, cfg.gamma)
            if n_demo:  # [demonstrations]
                dm = demo_replay.sample(n_demo, cfg.n_step, cfg.gamma)
                b = {key: np.concatenate([b[key], dm[key]]) for key in b}
                b["demo"] = np.arange(cfg.batch) >= cfg.batch - n_demo
            agent.update(b)

    def checkpoint():
        nonlocal validated, last_ckpt
        extra = {"steps": step, "episodes": episode, "budget_used_s": budget_used_s + time.monotonic() - start}
        if validate_episodes > 0 and step > warmup and validated != step:
            validated = step
            v = validator(agent, seed)  # the actors wait meanwhile: every core
            if log.validation(step, v):
                save_agent(out / "best.pt", agent, env_options or {}, {**extra, "validation": v, "log": log.state_dict()})
        extra["log"] = log.state_dict()
        save_agent(out / "agent.pt", agent, env_options or {}, extra)
        if keep_checkpoints:
            save_agent(out / "checkpoints" / f"agent-{step:07d}.pt", agent, env_options or {}, extra)
        log.checkpoint()
        last_ckpt = step

    env_seed = seed + 1000 * (episode0 + 1)
    threads = torch.get_num_threads()
    validator = Validator(make_validation_env or make_env, validate_episodes, validation_workers, threads)
    envs = []
    if parallel:
        source = ActorProcess(make_env, cfg, agent, steps, warmup, env_seed, seed, deadline, episodes_per_process,
                              actors)
        events, stepped = source.events(step0), source.stepped
        torch.set_num_threads(max(1, threads - actors))  # the actor processes have the other cores
    else:
        envs = [make_env() for _ in range(actors)]
        seeds, rngs = zip(*[actor_seeds(seed, env_seed, i) for i in range(actors)])
        rngs = [np.random.default_rng(r) for r in rngs]
        counter = iter(range(step0, steps))
        events = serial_rollouts(envs, agent.act, [make_noise(cfg, r) for r in rngs], rngs, warmup, seeds,
                                 claim=lambda: next(counter, None) if time.monotonic() < deadline else None)
        stepped = None
    try:
        for kind, payload, stream in events:
            if kind == "start":
                replay.start_episode(payload, stream)
            elif kind == "step":
                replay.add(*payload, stream=stream)
                step += 1
                if bar is not None:
                    bar.update(1)
                learn_until(step)
                if stepped is not None:
                    stepped(step)
                if step - last_ckpt >= checkpoint_every:
                    checkpoint()
            else:  # "episode"
                episode += 1
                payload.episode = episode
                log.episode(payload, step, resumed_s + time.perf_counter() - t0, agent.updates)
                if bar is not None:
                    bar.set_postfix(episodes=episode, ret20=f"{log.recent_return():.2f}")
        if bar is not None:
            bar.close()
        checkpoint()
    finally:
        events.close()  # an actor process still running is stopped
        torch.set_num_threads(threads)
        for env in envs:
            env.close()
        validator.close()
        log.close()
    wall = time.perf_counter() - t0
    return {"steps": step, "episodes": episode, "updates": agent.updates, "wall_s": wall,
            "steps_per_s": (step - step0) / max(wall, 1e-9), "replay_bytes_per_transition": replay.bytes_per_transition,
            "demonstration_transitions": demo_replay.size if demo_replay is not None else 0,
            "mean_return_last20": log.recent_return(),
            "best_validation_return": log.best_return if math.isfinite(log.best_return) else None}


def run(cfg, oracle: str, env_cfg, progress: bool = True) -> dict:
    """``berryrl train``: a ``berryrl.config.TrainConfig`` trained with reward oracle ``oracle`` ("truth"
    or a detector checkpoint) in environment ``env_cfg`` (``berryrl.env.EnvConfig``, which travels to
    every actor and to the checkpoints as it is). Checks every option before anything is written."""
    import functools
    import os

    from berrydet.device import pick_device

    from .env import ViewpointEnv, option_dict

    if oracle == "truth" and (env_cfg.oracle_size or cfg.oracle_device):
        raise RLError("--oracle-size and --oracle-device are a detector oracle's: give --detector CKPT")
    dev = str(pick_device(cfg.device))
    odev = str(pick_device(cfg.oracle_device)) if cfg.oracle_device else dev
    dcfg = cfg.ddpg()
    ViewpointEnv(oracle, env_cfg, device=odev).close()  # bad options fail here, in one line
    out = Path(cfg.out)
    if out.exists() and any(out.iterdir()) and not cfg.resume:
        raise RLError(f"{cfg.out} is not empty: use --resume to continue it or choose another --out")
    options = {"oracle": oracle, **option_dict(env_cfg)}
    make_env = functools.partial(ViewpointEnv, oracle, env_cfg, device=odev)
    make_validation_env = functools.partial(ViewpointEnv, oracle, replace(env_cfg, max_steps=PAPER_EPISODE_STEPS),
                                            device=odev)
    demo_list, planning_s = None, 0.0
    if cfg.demos:
        from . import demos as demos_mod

        t0 = time.monotonic()
        out.mkdir(parents=True, exist_ok=True)
        demo_list = demos_mod.plan_or_load(out / "demos.npz", make_env, cfg.demos, options, cfg.seed,
                                           workers=min(2, os.cpu_count() or 1), progress=progress,
                                           planner=cfg.demo_planner, miss_cost=cfg.demo_miss_cost)
        if not demo_list:
            raise RLError(f"no demonstration found on {cfg.demos} training plants (none rewarded within reach)")
        planning_s = time.monotonic() - t0  # planning counts against the training budget
    return train(make_env, dcfg, cfg.steps, cfg.out, seed=cfg.seed, parallel=not cfg.serial, device=dev,
                 resume=cfg.resume, checkpoint_every=cfg.checkpoint_every, env_options=options, progress=progress,
                 max_minutes=cfg.max_minutes, validate_episodes=cfg.validate_episodes,
                 keep_checkpoints=cfg.keep_checkpoints, make_validation_env=make_validation_env, demos=demo_list,
                 actors=cfg.actors, run_config=cfg, budget_used_s=planning_s, validation_workers=cfg.validation_workers)
