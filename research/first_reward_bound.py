"""How fast could any policy reach its first reward? An omniscient planner on the evaluation plants
(a measurement, not a test).

    python -m research.first_reward_bound [--agent agent.pt | --image-size 64 --render-size 128]
                                                     [--episodes 100] [--max-steps 20] [--grid 2] [--workers 2]
                                                     [--seed 0] [--compare runs/x/eval/episodes.csv ...]
                                                     [--out bound.csv]

For each evaluation plant ``EVAL_PLANT_BASE + k`` (the plants ``berryrl eval`` uses, with its seeds),
``berryrl.planners.shortest_first_reward`` probes the truth oracle ring by ring around j0 and gives
the fewest steps to a rewarded pose (exact up to the probe grid, action_bound / ``--grid``). Its mean
is what a policy that knew every plant's reward map would score on "timesteps until first reward".
Plants are planned in ``berrydata.pool`` worker processes (``--workers``), one environment each.

``--compare`` reads eval ``episodes.csv`` files (``berryrl.report.read_episodes``) and prints, per
policy, its mean steps over the plants it rewards beside the planner's mean on those same plants (its
mean on all plants is printed first): the paper's metric leaves out the episodes without a reward, so
a policy that gives up on the hard plants is measured on easier ones. ``--out`` writes one row per
plant, atomically after each plant (and is read back to skip plants finished with the same render
size, grid and step limit).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np


def _fail(msg: str):
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


def _env_options(a) -> dict:
    if a.agent:
        from berryrl.checkpoint import CheckpointError, load_agent

        try:
            _, c = load_agent(a.agent)
        except CheckpointError as e:
            _fail(str(e))
        if c["env"].get("oracle", "truth") != "truth":
            _fail(f"{a.agent} was trained with the oracle {c['env']['oracle']}; the planner probes the "
                  "truth oracle, so compare it with truth-rewarded runs only")
        return {k: v for k, v in c["env"].items() if k != "oracle"}
    return {"image_size": a.image_size, "render_size": a.render_size}


def _make_env(opts: dict):
    """A worker's environment (truth oracle), built once per process."""
    from berryrl.env import ViewpointEnv

    return ViewpointEnv("truth", **opts)


def _plant(env, task):
    """(k, max_steps, grid, seed) -> (k, plant id, steps, theta, phi, probes) on evaluation plant k."""
    from berryrl.env import EVAL_PLANT_BASE
    from berryrl.planners import shortest_first_reward

    k, max_steps, grid, seed = task
    steps, th, ph, probes = shortest_first_reward(env, EVAL_PLANT_BASE + k, max_steps, grid, seed + k)
    return k, EVAL_PLANT_BASE + k, steps, th, ph, probes


def main(argv=None):
    from berrydata import pool
    from berrydata.atomic import atomic_open
    from berryrl.report import read_episodes

    ap = argparse.ArgumentParser(prog="python -m research.first_reward_bound", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", default=None, help="take the environment options from this agent checkpoint")
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--render-size", type=int, default=128)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--max-steps", type=int, default=20)
    ap.add_argument("--grid", type=int, default=2, help="probes per action bound")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--compare", nargs="*", default=[])
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    opts = _env_options(a)
    if a.episodes < 1 or a.max_steps < 1 or a.grid < 1:
        _fail("--episodes, --max-steps and --grid must be >= 1")
    setting = [str(opts.get("render_size") or opts.get("image_size")), str(a.grid), str(a.max_steps)]
    done: dict[int, tuple] = {}
    if a.out and Path(a.out).exists():
        with open(a.out, newline="") as f:
            for r in csv.DictReader(f):
                if [r.get("render_size"), r.get("grid"), r.get("max_steps")] == setting:
                    done[int(r["episode"])] = (int(r["episode"]), int(r["plant_id"]), int(r["steps"]),
                                               float(r["theta"]), float(r["phi"]), int(r["probes"]))
    todo = [(k, a.max_steps, a.grid, a.seed) for k in range(a.episodes) if k not in done]
    for r in pool.imap(_make_env, (opts,), _plant, todo, a.workers, start="spawn"):
        done[r[0]] = r
        print(f"plant {r[0]:3d}: {r[2]:3d} steps ({r[5]} probes)", flush=True)
        if a.out:
            with atomic_open(a.out, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["episode", "plant_id", "steps", "theta", "phi", "probes", "render_size", "grid",
                            "max_steps"])
                w.writerows([*done[k], *setting] for k in sorted(done))
    rows = [done[k] for k in range(a.episodes)]
    best = {r[1]: r[2] for r in rows}
    found = [s for s in best.values() if s > 0]  # shortest_first_reward: -1 when no pose within --max-steps
    print(f"planner ({a.episodes} plants, {setting[0]} px renders, probes every 1/{a.grid} action bound): "
          f"mean {np.mean(found):.2f} steps to the first reward, {len(best) - len(found)} plants above "
          f"{a.max_steps}; a reward within one step on {sum(s == 1 for s in found)}")
    for path in a.compare:
        by: dict[str, dict[int, int]] = {}
        for e in read_episodes(path):
            by.setdefault(e.policy, {})[e.plant_id] = e.first_reward
        for pol, fr in by.items():
            got = [p for p, s in fr.items() if s > 0 and p in best]
            if not got:
                continue
            mine = np.mean([fr[p] for p in got])
            opt = [best[p] if best[p] > 0 else a.max_steps + 1 for p in got]
            print(f"{pol:>22}: {mine:5.2f} steps on the {len(got)} plants it rewards; the planner "
                  f"{np.mean(opt):5.2f} on those ({mine / np.mean(opt):.2f}x)")


if __name__ == "__main__":
    main()
