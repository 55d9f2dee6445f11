"""Pick the best of a run's saved agent snapshots on the validation plants (not a test).

    python bench/select_snapshot.py SNAPSHOT.pt ... [--episodes 20] [--rule return|targets] [--out best.pt]

Validation plants are VALID_PLANT_BASE + k, disjoint from the training and the evaluation plants, with
the seeds ``ddpg.validate`` uses (so ``--rule return`` reproduces ``berryrl train``'s validation.csv).

- ``--rule return``: the rule ``berryrl train`` applies at each checkpoint: the best mean return of the
  deterministic actor.
- ``--rule targets``: the issue's two targets, on the validation plants: the baselines π1-π5 run once,
  each snapshot runs as the agent and as the hybrid; a snapshot's margin is the smaller of
  (best baseline's mean steps to first reward - the agent's) / best baseline's, and
  (hybrid's mean return - best baseline's) / |best baseline's|; the largest margin wins.

Prints one line per snapshot.
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing as mp
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _job(job, episodes):
    """(snapshot, policy name) -> (snapshot, name, steps, mean return, mean steps to first reward, share without)."""
    import torch

    from berryrl.cli import make_policies
    from berryrl.ddpg import load_agent
    from berryrl.env import VALID_PLANT_BASE, ViewpointEnv
    from berryrl.evaluate import run_episode

    torch.set_num_threads(1)
    path, name = job
    _, c = load_agent(path)
    env = ViewpointEnv(c["env"].get("oracle", "truth"), **{k: v for k, v in c["env"].items() if k != "oracle"})
    pol = next(p for p in make_policies(env, path) if p.name == name)
    eps = [run_episode(env, pol, k, 0, VALID_PLANT_BASE) for k in range(episodes)]
    env.close()
    got = [e.first_reward for e in eps if e.first_reward > 0]
    return (path, name, c["extra"].get("steps"), float(np.mean([e.ret for e in eps])),
            float(np.mean(got)) if got else float("nan"), 1.0 - len(got) / episodes)


def main():
    from berryrl.evaluate import BASELINES

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("snapshots", nargs="+")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rule", choices=["return", "targets"], default="return")
    ap.add_argument("--out", default=None, help="copy the chosen snapshot here")
    a = ap.parse_args()
    jobs = [(p, "agent") for p in a.snapshots]
    if a.rule == "targets":
        jobs = [(a.snapshots[0], b) for b in BASELINES] + jobs + [(p, "hybrid") for p in a.snapshots]
    with mp.get_context("spawn").Pool(a.workers, maxtasksperchild=2) as pool:
        res = pool.map(functools.partial(_job, episodes=a.episodes), jobs, chunksize=1)
    by = {(r[0], r[1]): r for r in res}
    fmt = "{:>22} {:>8} return {:7.2f}  steps to first reward {:5.2f}  without {:.2f}"
    score = {}
    if a.rule == "targets":
        base = [by[(a.snapshots[0], b)] for b in BASELINES]
        for r in base:
            print(fmt.format(r[1], "", *r[3:]))
        b_steps = min(r[4] for r in base if r[4] == r[4])
        b_ret = max(r[3] for r in base)
        print(f"best baseline: steps {b_steps:.2f}, return {b_ret:.2f}")
    for p in sorted(a.snapshots, key=lambda p: by[(p, "agent")][2]):
        ag = by[(p, "agent")]
        print(fmt.format("agent " + Path(p).name, ag[2], *ag[3:]))
        if a.rule == "targets":
            hy = by[(p, "hybrid")]
            print(fmt.format("hybrid " + Path(p).name, hy[2], *hy[3:]))
            score[p] = min((b_steps - ag[4]) / b_steps, (hy[3] - b_ret) / abs(b_ret))
            print(f"{'':>22} margin {score[p]:+.3f}")
        else:
            score[p] = ag[3]
    best = max(score, key=score.get)
    print(f"chosen ({a.rule}): step {by[(best, 'agent')][2]}, score {score[best]:.3f}: {best}")
    if a.out:
        shutil.copy(best, a.out)


if __name__ == "__main__":
    main()
