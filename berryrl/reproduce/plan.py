"""``berryrl reproduce``'s plan: every command of every stage, written from the scale's configs."""

from __future__ import annotations

import shlex
from pathlib import Path

from .scales import DATASET, DETECTOR, Scale, agent_dir, cost_seeds, eval_dir, render_size

__all__ = ["plan", "command_line"]


def _cmd(tool: str, *args) -> list[str]:
    return [tool, *[str(a) for a in args]]


def plan(scale: Scale) -> dict[str, list[list[str]]]:
    """The commands of every stage, paths relative to the output folder (``berrydata``, ``berrydet`` and
    ``berryrl`` are each ``python -m`` that package)."""
    det = f"{DETECTOR}/best.pt"
    osz = ("--oracle-size", scale.oracle_size) if scale.oracle_size else ()
    size = render_size(scale)
    stages = {
        "dataset": [_cmd("berrydata", "collect", "--recipe", "paper", "--out", DATASET, *scale.collect_args(),
                         "--quiet")],
        "detector": [_cmd("berrydet", "train", DATASET, "--out", DETECTOR, *scale.detector_args(), "--quiet"),
                     _cmd("berrydet", "eval", det, "dataset", "--split", "test", "--out", "detector/eval")],
        "agents": [],
        "evaluations": [],
    }
    workers = ("--workers", scale.workers) if scale.workers else ()
    common = ("--plants", scale.plants, "--episodes", scale.episodes, "--render-size", size, *scale.eval_args, *workers,
              "--quiet")
    # seed by seed across the agents, so that a run stopped early has every agent's first seeds; each
    # training followed by its evaluations, so that a run moved to another machine needs no agent's
    # checkpoint but the one in training (docs/berryrl.md: a run across machines)
    shared = cost_seeds(scale)
    pairs = [(spec, spec.seeds[i]) for i in range(max(len(sp.seeds) for sp in scale.agents))
             for spec in scale.agents if i < len(spec.seeds)]
    for spec, seed in pairs:
        oracle = ("--detector", det, *osz) if spec.oracle == "detector" else ("--oracle", "truth", "--render-size", size)
        run = agent_dir(spec, seed)
        stages["agents"].append(_cmd("berryrl", "train", *oracle, *spec.args(), "--seed", seed, "--out", run, "--quiet"))
        # every seed as the agent and as its hybrid (the rows pool the seeds)
        agent = ("--agent", f"{run}/{scale.checkpoint_file()}", "--policies", "agent,hybrid")
        stages["agents"].append(
            _cmd("berryrl", "eval", *agent, "--detector", det, *osz, *common, "--out", eval_dir(Path(run).name, "detector")))
        if seed in shared and spec.role in ("headline", "truth"):  # the cost table's cells of this seed
            stages["agents"].append(
                _cmd("berryrl", "eval", *agent, "--oracle", "truth", *common, "--out", eval_dir(Path(run).name, "truth")))
    stages["evaluations"].append(
        _cmd("berryrl", "eval", "--detector", det, *osz, *common, "--out", eval_dir("baselines", "detector")))
    return stages


def command_line(cmd: list[str]) -> str:
    """A stage command as a user types it in the output folder."""
    return shlex.join(cmd)
