"""Pick the best of a run's saved agent snapshots on the validation plants (not a test).

    python bench/select_snapshot.py SNAPSHOT.pt ... [--episodes 10] [--workers 2] [--out best.pt]

The same rule ``berryrl train`` applies at each checkpoint (``ddpg.validate``: the deterministic actor
on validation plants VALID_PLANT_BASE + k, disjoint from training and evaluation plants; best mean
return), for runs whose checkpoints were kept as separate files. Prints one line per snapshot.
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing as mp
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _one(path, episodes):
    import torch

    from berryrl.ddpg import load_agent, validate
    from berryrl.env import ViewpointEnv

    torch.set_num_threads(1)
    agent, c = load_agent(path)
    env = ViewpointEnv(c["env"].get("oracle", "truth"), **{k: v for k, v in c["env"].items() if k != "oracle"})
    v = validate(env, agent, episodes)
    env.close()
    return path, c["extra"].get("steps"), v


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("snapshots", nargs="+")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="copy the best snapshot here")
    a = ap.parse_args()
    with mp.get_context("spawn").Pool(a.workers) as pool:
        res = pool.map(functools.partial(_one, episodes=a.episodes), a.snapshots)
    res.sort(key=lambda r: r[1])
    for path, step, v in res:
        print(f"{step:>8} {v['mean_return']:8.2f} {v['mean_steps_to_reward']:6.2f} {v['share_without_reward']:.2f}  {path}")
    best = max(res, key=lambda r: r[2]["mean_return"])
    print(f"best: step {best[1]}, validation mean return {best[2]['mean_return']:.2f}: {best[0]}")
    if a.out:
        shutil.copy(best[0], a.out)


if __name__ == "__main__":
    main()
