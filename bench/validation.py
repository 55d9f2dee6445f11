"""Benchmark of berryrl's validation (not a test): seconds for one validation of an agent on the protocol's
30 validation plants, its environments stepped one at a time or together.

    python bench/validation.py [--detector runs/paper-tiny05/best.pt] [--oracle-size 320] [--envs 1,8]
                               [--episodes 30] [--repeats 2] [--threads 2]

Each configuration runs ``berryrl.ddpg.validate`` (what ``berryrl train`` runs at each checkpoint) with
the same agent (the preset berry's networks, a seeded fresh agent: its episodes are the ones an early
checkpoint runs) on the same plants, alternating configurations in each repeat; the median is printed,
with the mean return to show that the configurations ran the same episodes (up to the last bits of
a batched network). ``--envs 1`` is validation one plant after another, as before environments were
stepped together. Without --detector the truth oracle rewards, on renders of --render-size.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main():
    import torch

    from berryrl import ddpg
    from berryrl.agent import Agent
    from berryrl.env import ViewpointEnv

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--detector", default=None)
    ap.add_argument("--oracle-size", type=int, default=None)
    ap.add_argument("--render-size", type=int, default=320)
    ap.add_argument("--envs", default="1,8")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    oracle = args.detector or "truth"
    opts = dict(image_size=64, observe_confidence=True, max_steps=100)
    opts.update({"oracle_size": args.oracle_size} if args.detector else {"render_size": args.render_size})
    make_env = functools.partial(ViewpointEnv, oracle, **opts)
    probe = make_env()
    shape, joints = probe.observation_space["image"].shape, probe.observation_space["joints"].shape[0]
    probe.close()
    agent = Agent(ddpg.preset("berry"), shape, joints, "cpu", seed=0)
    counts = [int(x) for x in args.envs.split(",")]
    envs = {n: [make_env() for _ in range(n)] for n in counts}
    for n in counts:  # a warm-up plant each (contexts, shaders, first allocations)
        ddpg.validate(envs[n], agent, 1, seed=99)
    print(f"oracle {oracle}{f' at {args.oracle_size} px' if args.oracle_size else ''}; {args.episodes} validation "
          f"plants; torch threads {torch.get_num_threads()}; median of {args.repeats}")
    secs, ret = {n: [] for n in counts}, {}
    for _ in range(args.repeats):
        for n in counts:
            t = time.perf_counter()
            v = ddpg.validate(envs[n], agent, args.episodes)
            secs[n].append(time.perf_counter() - t)
            ret[n] = v["mean_return"]
    base = statistics.median(secs[counts[0]])
    print(f"{'envs':>5} {'seconds':>8} {'vs ' + str(counts[0]):>7} {'mean return':>12}")
    for n in counts:
        m = statistics.median(secs[n])
        print(f"{n:>5} {m:>8.1f} {base / m:>6.2f}x {ret[n]:>12.3f}   (runs: {', '.join(f'{x:.1f}' for x in secs[n])})")
    for es in envs.values():
        for e in es:
            e.close()


if __name__ == "__main__":
    main()
