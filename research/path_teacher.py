"""The "path" planner's search path as a scripted policy on the 100 evaluation plants (a measurement,
not a test): the teacher of a ``berryrl train --demos N --demo-planner path`` run, scored like ``berryrl eval``.

    python -m research.path_teacher runs/x/demos.npz [--episodes 100] [--workers 2] [--seed 0]

The policy is what the demonstrations did: stand while the view is rewarded (the oracle's confidence
>= P_thresh), else, when the pose is a vertex of the path (rounded to the action bound's grid around
j0), the path's next move; off the path or past its end, π2 (random in bounds). It knows nothing of a
plant but what it sees at the pose, so it is a fair reference for the learned agent: how much of the
agent's score its teacher already had. Its episodes run through ``berryrl.evaluate.evaluate`` (the
evaluation's plants, seeds and worker processes) and are summarised by ``berryrl.stats.summarize``.
"""

from __future__ import annotations

import argparse
import functools
import sys

import numpy as np


class PathPolicy:
    name = "path_teacher"

    def __init__(self, path, start, bound, p_thresh, workspace):
        self.next = {tuple(p): (q[0] - p[0], q[1] - p[1]) for p, q in zip(path, path[1:])}
        self.start, self.bound, self.p_thresh, self.ws = start, bound, p_thresh, workspace
        self.rng = np.random.default_rng(0)

    def reset(self, rng=None):
        if rng is not None:
            self.rng = rng

    def act(self, obs, info):
        from berryrl.env import wrap_angle
        from berryrl.policies import in_bounds

        if info["confidence"] >= self.p_thresh:
            return np.zeros(2)
        i = round(wrap_angle(info["theta"] - self.start[0]) / self.bound)
        j = round((info["phi"] - self.start[1]) / self.bound)
        a = self.next.get((i, j))
        a = np.array(a, float) if a is not None else self.rng.uniform(-1.0, 1.0, 2)
        return in_bounds(a, info["theta"], info["phi"], self.ws, self.bound)


def _policies(env, path):
    cfg = env.unwrapped.config
    return [PathPolicy(path, cfg.start, cfg.action_bound, cfg.p_thresh, env.unwrapped.workspace)]


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m research.path_teacher",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("demos")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    from berryrl import demos as D
    from berryrl.env import ViewpointEnv, evaluation_options
    from berryrl.errors import RLError
    from berryrl.evaluate import evaluate
    from berryrl.stats import summarize

    try:
        path = D.saved_search_path(a.demos)
        opts = D.planned_env_options(a.demos)
    except RLError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    if not path:
        print(f"error: {a.demos} holds no search path (planned with --demo-planner nearest)", file=sys.stderr)
        sys.exit(2)
    oracle = opts.pop("oracle", "truth")
    make_env = functools.partial(ViewpointEnv, oracle, **evaluation_options(opts))
    res = evaluate(make_env, functools.partial(_policies, path=path), ["path_teacher"], a.episodes, a.seed, a.workers)
    (row,) = summarize(res)
    print(f"search path of {len(path) - 1} moves: {path}")
    print(f"path teacher on {a.episodes} evaluation plants: return {row['mean_return']:.2f} ± {row['return_ci95']:.2f}, "
          f"steps to first reward {row['mean_steps_to_reward']:.2f} ± {row['steps_ci95']:.2f}, "
          f"without one {row['share_without_reward']:.0%}; long episodes high / low / none "
          f"{row['fixation_high']} / {row['fixation_low']} / {row['fixation_none']} of {row['long_episodes']}")
    firsts = np.array([e.first_reward for e in res])  # Episode.first_reward: -1 without a rewarded step
    print(f"rewarded at step 1: {int((firsts == 1).sum())}; within the path ({len(path) - 1} steps): "
          f"{int(((firsts > 0) & (firsts <= len(path) - 1)).sum())}")


if __name__ == "__main__":
    main()
