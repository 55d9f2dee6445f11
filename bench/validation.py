"""Benchmark of berryrl's validation (not a test): seconds for one validation of an agent on the protocol's
30 validation plants, its environments stepped one at a time or together, in this process alone or shared
with worker processes.

    python bench/validation.py [--detector runs/paper-tiny05/best.pt] [--oracle-size 320] [--envs 1,8]
                               [--workers 1] [--episodes 30] [--repeats 2] [--threads 2]

Each configuration runs ``berryrl.ddpg.validate`` (what ``berryrl train`` runs at each checkpoint) with
the same agent (the preset berry's networks, a seeded fresh agent: its episodes are the ones an early
checkpoint runs) on the same plants, alternating configurations in each repeat; the median is printed,
with the mean return to show that the configurations ran the same episodes (up to the last bits of
a batched network). ``--envs N``: N environments in this process, on every torch thread (``--envs 1``
is validation one plant after another, as before environments were stepped together; 8 is
``berryrl train --validation-workers 0``). ``--workers P``: as ``berryrl train --validation-workers P``
runs it, the plants dealt into P + 1 shares of ``VALIDATION_ENVS // (P + 1)`` environments, one here
and one in each process of a ``ValidationPool``, the torch threads divided among them. Without
--detector the truth oracle rewards, on renders of --render-size.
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
    from berryrl.validation import Validator, validate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--detector", default=None)
    ap.add_argument("--oracle-size", type=int, default=None)
    ap.add_argument("--render-size", type=int, default=320)
    ap.add_argument("--envs", default="1,8", help="environment counts in this process alone ('' for none)")
    ap.add_argument("--workers", default="1", help="pool sizes, as --validation-workers ('' for none)")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    threads = torch.get_num_threads()
    oracle = args.detector or "truth"
    opts = dict(image_size=64, observe_confidence=True, max_steps=100)
    opts.update({"oracle_size": args.oracle_size} if args.detector else {"render_size": args.render_size})
    make_env = functools.partial(ViewpointEnv, oracle, **opts)
    probe = make_env()
    shape, joints = probe.observation_space["image"].shape, probe.observation_space["joints"].shape[0]
    probe.close()
    agent = Agent(ddpg.preset("berry"), shape, joints, "cpu", seed=0)
    configs = []  # (name, worker processes, (plants, seed) -> validate's dict, close)
    for n in [int(x) for x in args.envs.split(",") if x]:
        envs = [make_env() for _ in range(n)]
        configs.append((f"{n} envs here", 0, lambda k, seed=0, envs=envs: validate(envs, agent, k, seed),
                        lambda envs=envs: [e.close() for e in envs]))
    for p in [int(x) for x in args.workers.split(",") if x]:
        v = Validator(make_env, args.episodes, p, threads)
        configs.append((f"{p} worker(s), {v.envs_here} envs a share", v.workers,
                        lambda k, seed=0, v=v: v(agent, seed, k), v.close))

    for _, workers, run, _ in configs:  # a warm-up plant a process (contexts, shaders, first allocations)
        run(1 + workers, seed=99)
    print(f"oracle {oracle}{f' at {args.oracle_size} px' if args.oracle_size else ''}; {args.episodes} validation "
          f"plants; torch threads {threads}; median of {args.repeats}")
    secs, ret = {c[0]: [] for c in configs}, {}
    for _ in range(args.repeats):
        for name, _, run, _ in configs:
            t = time.perf_counter()
            r = run(args.episodes)
            secs[name].append(time.perf_counter() - t)
            ret[name] = r["mean_return"]
    base = statistics.median(secs[configs[0][0]])
    print(f"{'configuration':>30} {'seconds':>8} {'vs first':>8} {'mean return':>12}")
    for name, _, _, close in configs:
        m = statistics.median(secs[name])
        print(f"{name:>30} {m:>8.1f} {base / m:>7.2f}x {ret[name]:>12.3f}   (runs: {', '.join(f'{x:.1f}' for x in secs[name])})")
        close()


if __name__ == "__main__":
    main()
