"""Pick the best of a run's saved agent snapshots on the validation plants (a measurement, not a test).

    python -m research.select_snapshot SNAPSHOT.pt ... [--episodes 20] [--rule return|claims|steps]
                                                  [--workers 2] [--out best.pt] [--cache results.json]

Validation plants are VALID_PLANT_BASE + k, disjoint from the training and the evaluation plants, with
the seeds ``ddpg.validate`` uses (so ``--rule return`` reproduces ``berryrl train``'s validation.csv).

- ``--rule return``: the rule ``berryrl train`` applies at each checkpoint: the best mean return of the
  deterministic actor.
- ``--rule claims``: the paper's two claims (the agent faster to its first reward than every baseline,
  the hybrid above every baseline on return), on the validation plants: the baselines π1-π5 run once,
  each snapshot runs as the agent and as the hybrid; a snapshot's margin is the smaller of
  (best baseline's mean steps to first reward - the agent's) / best baseline's, and
  (hybrid's mean return - best baseline's) / |best baseline's|; the largest margin wins.
- ``--rule steps``: the first of them alone, cheap enough for many validation plants: every episode
  stops at its first reward (the steps metric does not need the rest, so the returns printed are only
  the prefixes'), the baselines run once for reference, and the agent with the fewest mean steps to
  first reward wins (episodes without a reward excluded, as ``berryrl eval`` does; their share is
  printed, and a tie goes to the smaller share). It does not look at the hybrid's return.

The first reward is ``berryrl.episode``'s (the first step that earned R_detect). Each (snapshot,
policy) job runs in a ``berrydata.pool`` worker process (``--workers``; one torch thread each).

``--cache FILE`` keeps every (policy, snapshot) result as it finishes (written atomically), so a later
call with more snapshots (e.g. while training still writes them) runs only what is new. A baseline's
result is keyed by the environment options and the number of plants (it does not depend on the
snapshot), an agent's or hybrid's by the snapshot's path, size and modification time as well.

Prints one line per snapshot.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import shutil
from pathlib import Path

import numpy as np


class _Worker:
    """A worker process's settings; in a worker (not inline) one torch thread, the workers side by side
    on the cores."""

    def __init__(self, episodes: int, until_first_reward: bool):
        if mp.parent_process() is not None:
            import torch

            torch.set_num_threads(1)
        self.episodes, self.until_first_reward = episodes, until_first_reward


def _job(w: _Worker, job):
    """(snapshot, policy name) -> (snapshot, name, steps, mean return, mean steps to first reward, share without)."""
    from berryrl.checkpoint import load_agent
    from berryrl.env import VALID_PLANT_BASE, ViewpointEnv, evaluation_options
    from berryrl.evaluate import make_policies, run_episode

    path, name = job
    _, c = load_agent(path)
    env = ViewpointEnv(c["env"].get("oracle", "truth"),
                       **evaluation_options({k: v for k, v in c["env"].items() if k != "oracle"}))
    pol = next(p for p in make_policies(env, path) if p.name == name)
    eps = [run_episode(env, pol, k, 0, VALID_PLANT_BASE, w.until_first_reward) for k in range(w.episodes)]
    env.close()
    got = [e.first_reward for e in eps if e.first_reward > 0]  # Episode.first_reward: -1 without a rewarded step
    return (path, name, c["extra"].get("steps"), float(np.mean([e.ret for e in eps])),
            float(np.mean(got)) if got else float("nan"), 1.0 - len(got) / w.episodes)


def _key(job, episodes, baselines, until_first_reward=False):
    """The cache key of a job: baselines by environment options, snapshots by file identity."""
    import torch

    from berryrl.env import evaluation_options

    path, name = job
    env = evaluation_options(torch.load(path, map_location="cpu", weights_only=True)["env"])
    env = {k: (str(v) if k == "oracle" else v) for k, v in env.items()}
    key = {"policy": name, "episodes": episodes, "env": env}
    if until_first_reward:  # absent otherwise, so caches written before this option still match
        key["until_first_reward"] = True
    if name not in baselines:
        st = os.stat(path)
        key.update(snapshot=str(Path(path).resolve()), size=st.st_size, mtime=st.st_mtime)
    return json.dumps(key, sort_keys=True)


def main(argv=None):
    from berrydata import pool
    from berrydata.atomic import atomic_write_json
    from berryrl.stats import BASELINES

    ap = argparse.ArgumentParser(prog="python -m research.select_snapshot", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("snapshots", nargs="+")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rule", choices=["return", "claims", "steps"], default="return")
    ap.add_argument("--out", default=None, help="copy the chosen snapshot here")
    ap.add_argument("--cache", default=None, help="JSON file of finished results, read and extended")
    a = ap.parse_args(argv)
    if a.episodes < 1 or a.workers < 1:
        ap.error("--episodes and --workers must be at least 1")
    short = a.rule == "steps"
    jobs = [(p, "agent") for p in a.snapshots]
    if a.rule != "return":
        jobs = [(a.snapshots[0], b) for b in BASELINES] + jobs
    if a.rule == "claims":
        jobs += [(p, "hybrid") for p in a.snapshots]
    keys = {job: _key(job, a.episodes, BASELINES, short) for job in jobs}
    cache = json.loads(Path(a.cache).read_text()) if a.cache and Path(a.cache).exists() else {}
    by = {job: (job[0], job[1], *cache[keys[job]]) for job in jobs if keys[job] in cache}
    todo = [job for job in jobs if job not in by]
    # a job is a.episodes plants: a process is replaced after its share of pool.PLANTS_PER_PROCESS plants
    per_process = max(1, pool.PLANTS_PER_PROCESS // a.episodes)
    for r in pool.imap(_Worker, (a.episodes, short), _job, todo, a.workers if len(todo) > 1 else 1,
                       start="spawn", tasks_per_process=per_process):
        by[(r[0], r[1])] = r
        if a.cache:
            cache[keys[(r[0], r[1])]] = list(r[2:])
            atomic_write_json(a.cache, cache, indent=1)
    # with --rule steps the returns are only the prefixes' up to the first reward (see above)
    fmt = "{:>22} {:>8} return {:7.2f}  steps to first reward {:5.2f}  without {:.2f}"
    score = {}
    if a.rule != "return":
        base = [by[(a.snapshots[0], b)] for b in BASELINES]
        for r in base:
            print(fmt.format(r[1], "", *r[3:]))
        b_steps = min(r[4] for r in base if r[4] == r[4])
        b_ret = max(r[3] for r in base)
        print(f"best baseline: steps {b_steps:.2f}" + ("" if short else f", return {b_ret:.2f}"))
    for p in sorted(a.snapshots, key=lambda p: by[(p, "agent")][2]):
        ag = by[(p, "agent")]
        print(fmt.format("agent " + Path(p).name, ag[2], *ag[3:]))
        if a.rule == "claims":
            hy = by[(p, "hybrid")]
            print(fmt.format("hybrid " + Path(p).name, hy[2], *hy[3:]))
            score[p] = min((b_steps - ag[4]) / b_steps, (hy[3] - b_ret) / abs(b_ret))
            print(f"{'':>22} margin {score[p]:+.3f}")
        elif a.rule == "steps":  # fewest steps (a reward on no episode ranks last), then the smaller share without
            score[p] = (-ag[4] if ag[4] == ag[4] else -np.inf, -ag[5])
            print(f"{'':>22} margin {(b_steps - ag[4]) / b_steps:+.3f} against the fastest baseline")
        else:
            score[p] = ag[3]
    best = max(score, key=score.get)
    shown = f"mean steps {-score[best][0]:.3f}" if a.rule == "steps" else f"score {score[best]:.3f}"
    print(f"chosen ({a.rule}): step {by[(best, 'agent')][2]}, {shown}: {best}")
    if a.out:
        shutil.copy(best, a.out)


if __name__ == "__main__":
    main()
