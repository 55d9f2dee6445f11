"""Where does an agent go first? Its first action at j0 on the validation plants (a measurement, not a test).

    python -m research.first_moves runs/x/best.pt [runs/x/checkpoints/agent-0010000.pt ...] [--episodes 20]

For each checkpoint, the deterministic actor's first action (in units of the action bound) on
validation plants ``VALID_PLANT_BASE + k`` (the plants ``berryrl train`` validates on, with its seeds),
split by whether the start view is already rewarded (a standing first step there would earn R_detect:
the oracle's confidence at j0 >= P_thresh):
- on rewarded start views the fastest policy stays: the first step is then rewarded too
  (``max |a|`` near 0);
- on the others, the spread of the first action across plants shows how much it depends on what the
  camera sees (a spread near 0 is an open-loop first move, the same on every plant).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def first_moves(path: str, episodes: int) -> dict:
    """The first actions of checkpoint ``path`` on ``episodes`` validation plants: its training steps,
    the number of rewarded start views, ``max |a|`` on each of those, and the mean and spread of the
    first action on the other starts."""
    from berryrl.checkpoint import load_agent
    from berryrl.env import VALID_PLANT_BASE, ViewpointEnv, evaluation_options

    agent, c = load_agent(path)
    env = ViewpointEnv(c["env"].get("oracle", "truth"),
                       **evaluation_options({k: v for k, v in c["env"].items() if k != "oracle"}))
    acts, rewarded = [], []
    for k in range(episodes):
        obs, info = env.reset(seed=k, options={"plant_id": VALID_PLANT_BASE + k})
        acts.append(agent.act(obs))
        rewarded.append(env.unwrapped.probe(info["theta"], info["phi"]).confidence >= env.unwrapped.config.p_thresh)
    env.close()
    a, hi = np.array(acts), np.array(rewarded)
    return {"steps": c["extra"].get("steps"), "rewarded_starts": int(hi.sum()),
            "stay_max_abs": np.abs(a[hi]).max(1) if hi.any() else np.array([]),
            "mean": a[~hi].mean(0) if (~hi).any() else np.full(2, np.nan),
            "std": a[~hi].std(0) if (~hi).any() else np.full(2, np.nan)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.first_moves",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--episodes", type=int, default=20)
    a = ap.parse_args(argv)
    if a.episodes < 1:
        print("error: --episodes must be >= 1", file=sys.stderr)
        return 2
    missing = [p for p in a.checkpoints if not Path(p).is_file()]
    if missing:
        print(f"error: checkpoint {missing[0]} does not exist", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(1)
    print("checkpoint | steps | rewarded starts | max |a| on each (stay = 0) | other starts: mean (dθ, dφ) | std")
    for p in a.checkpoints:
        r = first_moves(p, a.episodes)
        print(f"{p} | {r['steps']} | {r['rewarded_starts']} of {a.episodes} | "
              f"{' '.join(f'{x:.2f}' for x in r['stay_max_abs'])} | "
              f"({r['mean'][0]:+.2f}, {r['mean'][1]:+.2f}) | ({r['std'][0]:.2f}, {r['std'][1]:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
