"""Where a detector oracle's false and missed rewards come from: π3 (downward, which does not read the
oracle, so every detector judges the same frames) on the first 20 evaluation plants, the detector at 320
px; each false reward (detector confidence >= 0.6, truth's < 0.6) binned by the truth's confidence on
that frame (the largest visible fraction of a ripe berry with >= 4 visible pixels), each missed one by
the detector's confidence.

    python docs/experiments/2026-12-17-oracle-candidates/false_rewards.py NAME=CKPT ... > false_rewards.txt
"""
import sys

import numpy as np

from berryrl.env import EVAL_PLANT_BASE, ViewpointEnv
from berryrl.policies import DownwardPolicy

PLANTS, SIZE, P = 20, 320, 0.6
TRUTH_BINS = ["no ripe berry (truth 0)", "ripe berry < 50 % visible", "ripe berry 50-60 % visible"]
DET_BINS = [(0.0, 0.3, "detector < 0.3"), (0.3, 0.5, "detector 0.3-0.5"), (0.5, 0.6, "detector 0.5-0.6")]


def frames(ckpt: str) -> np.ndarray:
    """(detector confidence, truth confidence) of every step of π3's episodes."""
    env = ViewpointEnv(ckpt, oracle_size=SIZE, render_size=SIZE, image_size=64, split="eval")
    pol = DownwardPolicy(env.config.workspace, env.config.action_bound)
    out = []
    for k in range(PLANTS):
        pol.reset(np.random.default_rng(k))
        obs, info = env.reset(seed=k, options={"plant_id": EVAL_PLANT_BASE + k})
        while True:
            obs, r, term, trunc, info = env.step(pol.act(obs, info))
            out.append((info["confidence"], info["truth_confidence"]))
            if term or trunc:
                break
    env.close()
    return np.array(out, float)


def main():
    print("| detector | steps | both reward | false rewards | " + " | ".join(TRUTH_BINS)
          + " | missed rewards | " + " | ".join(b[2] for b in DET_BINS) + " |")
    print("|---|---|---|---|" + "---|" * len(TRUTH_BINS) + "---|" + "---|" * len(DET_BINS))
    for arg in sys.argv[1:]:
        name, ckpt = arg.split("=", 1)
        f = frames(ckpt)
        det, tru = f[:, 0] >= P, f[:, 1] >= P
        false, missed = f[det & ~tru], f[~det & tru]
        t = false[:, 1]
        tb = [int((t == 0).sum()), int(((t > 0) & (t < 0.5)).sum()), int(((t >= 0.5) & (t < P)).sum())]
        db = [int(((missed[:, 0] >= lo) & (missed[:, 0] < hi)).sum()) for lo, hi, _ in DET_BINS]
        print(f"| {name} | {len(f)} | {int((det & tru).sum())} | {len(false)} | " + " | ".join(map(str, tb))
              + f" | {len(missed)} | " + " | ".join(map(str, db)) + " |")


if __name__ == "__main__":
    main()
