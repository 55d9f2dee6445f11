"""The paper's evaluation: every policy on the same unseen plants.

Episode k of every policy runs on plant ``base + k`` of a plant set of ``berryrl.protocol`` (``berryrl
eval --plants evaluation|validation|test``; the validation plants as ``ddpg.validate`` runs them), k
from ``first`` (``--first-plant``), with the environment reset by seed ``seed + k`` (so the same
lighting and pixel noise stream) and the policy's own generator from ``SeedSequence([seed, 5, k])``:
policies differ only in what they do. Each episode is a ``berryrl.episode.Episode`` (return, length, first_reward,
terminated, trajectory).

``run_evaluation`` is ``berryrl eval``: the policies (``make_policies``: the five baselines, and the
agent and the hybrid given an agent checkpoint), their episodes (``evaluate``, in worker processes
from ``berrydata.pool``), the statistics (``berryrl.stats``) and the folder (``berryrl.report``).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Callable

import numpy as np

from berrydata import pool

from .env import rollout
from .episode import Episode
from .errors import RLError
from .protocol import EVAL_PLANT_BASE, PLANT_SETS, check_final_test, checkpoint_kind, plant_range, run_dir_of
from .report import BASELINE_IMAGE_SIZE, file_sha256

__all__ = ["run_episode", "evaluate", "make_policies", "run_evaluation", "BASELINE_IMAGE_SIZE", "PLANTS"]

PLANTS = {name: s.base for name, s in PLANT_SETS.items()}  # each plant set's plant 0


def run_episode(env, policy, k: int, seed: int, plant_base: int = EVAL_PLANT_BASE,
                until_first_reward: bool = False) -> Episode:
    """Policy ``policy`` on evaluation episode ``k`` (plant ``plant_base + k``: an evaluation plant, or
    with ``plant_base=VALID_PLANT_BASE`` a validation plant); ``until_first_reward`` as in ``rollout``."""
    policy.reset(np.random.default_rng(np.random.SeedSequence([seed, 5, k])))
    ep = rollout(env, policy.act, seed + k, plant_base + k, until_first_reward)
    ep.policy, ep.episode = policy.name, k
    return ep


class _Worker:
    """A worker's environment and policies, built once per process; ``one_thread`` in worker processes
    (side by side on the cores), never in the calling process."""

    def __init__(self, make_env: Callable, make_policies: Callable, one_thread: bool):
        if one_thread:
            import torch

            torch.set_num_threads(1)
        self.env = make_env()
        self.policies = {p.name: p for p in make_policies(self.env)}

    def close(self):
        self.env.close()


def _run_task(w: _Worker, task) -> Episode:
    name, k, seed, plant_base = task
    return run_episode(w.env, w.policies[name], k, seed, plant_base)


def evaluate(make_env: Callable, make_policies: Callable, names: list[str], episodes: int, seed: int = 0,
             workers: int = 1, progress: Callable | None = None, plant_base: int = EVAL_PLANT_BASE,
             first: int = 0) -> list[Episode]:
    """Every policy in ``names`` on episodes first .. first+episodes-1 (plants ``plant_base + k``: a plant
    set of ``berryrl.protocol``). ``make_env()`` builds an environment and ``make_policies(env)`` the
    policies (both picklable for workers > 1). Results in (names, episode) order, the same for any
    number of workers."""
    tasks = [(n, k, seed, plant_base) for n in names for k in range(first, first + episodes)]
    out = []
    for r in pool.imap(_Worker, (make_env, make_policies, workers > 1), _run_task, tasks, workers, start="spawn"):
        out.append(r)
        if progress:
            progress(r)
    rank = {n: i for i, n in enumerate(names)}
    return sorted(out, key=lambda r: (rank[r.policy], r.episode))


def make_policies(env, agent_path=None, device="cpu"):
    """The baselines, then the agent and the hybrid when an agent checkpoint is given (picklable for workers)."""
    from .policies import AgentPolicy, HybridPolicy, baselines

    cfg = env.unwrapped.config
    pols = baselines(cfg.workspace, cfg.action_bound)
    if agent_path:
        from .checkpoint import load_agent

        agent, _ = load_agent(agent_path, device)
        pols += [AgentPolicy(agent, cfg.workspace, cfg.action_bound), HybridPolicy(agent, cfg.workspace, cfg.action_bound)]
    return pols


def _agent_run(agent_path) -> dict:
    """What the evaluated agent is: its run's ``config.json`` (``agent_run``: the preset and every resolved
    field, its training seed among them) and which of the run's checkpoints it is (``agent_checkpoint``:
    "best", "last" or the snapshot's file name), for pooling the seeds of a configuration
    (``berryrl.rlstats``), and the checkpoint file's SHA-256 (``agent_sha256``: what tells two trainings
    apart whose run folders have the same name); empty without an agent."""
    if not agent_path:
        return {}
    import json

    try:
        config = json.loads((run_dir_of(agent_path) / "config.json").read_text())
    except (OSError, ValueError):
        config = None
    digest = {"agent_sha256": file_sha256(agent_path)} if Path(agent_path).is_file() else {}
    return {"agent_run": config, "agent_checkpoint": checkpoint_kind(agent_path), **digest}


def run_evaluation(out, oracle: str, agent_path=None, episodes: int = 100, plants: str = "evaluation",
                   policies: list[str] | None = None, render_size: int | None = None, max_steps: int | None = None,
                   seed: int = 0, workers: int = 1, trajectories: int = 4, device="cpu", renderer: str | None = None,
                   progress: Callable | None = None, oracle_size: int | None = None,
                   first_plant: int = 0) -> tuple[list[dict], dict]:
    """``berryrl eval``: the baselines (and the agent and the hybrid of ``agent_path``) on ``episodes``
    plants from plant ``first_plant`` of set ``plants`` ("evaluation", "validation" or "test":
    ``berryrl.protocol``), written to ``out`` (``report.write_results``, the
    bar charts, ``trajectories`` trajectory pictures per policy). The environment is the agent's
    (without its oracle; with a detector, the detector's input size) in the paper's ``max_steps``-step
    episodes (default ``env.PAPER_EPISODE_STEPS``); ``oracle_size`` runs a detector oracle at that input
    side (default: its training size, whatever the agent was trained with). Returns (per-policy rows, meta)."""
    from berrydata.plant import generate_plant
    from berrydata.seeds import plant_rng

    from . import report, stats
    from .checkpoint import load_agent
    from .env import PAPER_EPISODE_STEPS, ViewpointEnv, evaluation_options

    if episodes < 1:
        raise RLError(f"episodes must be >= 1, got {episodes}")
    ids = plant_range(plants, episodes, first_plant)
    check_final_test(plants, agent_path)
    opts = {"image_size": BASELINE_IMAGE_SIZE}
    if agent_path:
        _, c = load_agent(agent_path)
        opts = {k: v for k, v in c["env"].items() if k not in ("oracle", "oracle_size")}
        if oracle != "truth":
            opts.pop("render_size", None)  # the detector's input size
    if render_size:
        opts["render_size"] = render_size
    if oracle_size:
        opts["oracle_size"] = oracle_size
    if renderer:
        opts["renderer"] = renderer
    opts = evaluation_options(opts, PAPER_EPISODE_STEPS if max_steps is None else max_steps)
    opts["split"] = "eval"
    env = ViewpointEnv(oracle, device=device, **opts)
    names = [p.name for p in make_policies(env, agent_path, device)]
    plant_cfg, plant_seed = env.unwrapped.config.plant, env.unwrapped.config.plant_seed
    env.close()
    if policies:
        bad = [p for p in policies if p not in names]
        if bad:
            raise RLError(f"unknown policy {bad[0]!r} (available: {', '.join(names)})")
        names = [n for n in names if n in policies]
    make_env = functools.partial(ViewpointEnv, oracle, device=device, **opts)
    make_pols = functools.partial(make_policies, agent_path=agent_path, device=device)
    results = evaluate(make_env, make_pols, names, episodes, seed, workers, progress, PLANTS[plants], first_plant)
    rows = stats.summarize(results, names)
    digest = {} if oracle == "truth" else {"oracle_sha256": report.file_sha256(oracle)}
    meta = {"agent": agent_path, **_agent_run(agent_path), "oracle": oracle, **digest, "episodes": episodes,
            "plants": plants, "first_plant": first_plant, "plant_ids": [ids.start, ids.stop - 1], "seed": seed,
            "env": opts, "headline": stats.headline(rows, results)}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    report.plot_bars(rows, out)
    if trajectories > 0:
        def plant_for(pid):
            return generate_plant(plant_cfg, plant_rng(plant_seed, pid), pid)

        for n in names:
            report.plot_trajectories(results, n, out / f"trajectories_{n}.png", plant_for, trajectories)
    report.write_results(out, results, rows, meta)  # results.json last: a folder that has it is complete
    return rows, meta
