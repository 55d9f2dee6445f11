"""Where a detector-rewarded training step's time goes on this machine, in one process at one torch thread
(what each of berryrl train's two processes has on 2 cores): the actor's environment step (render,
oracle, the truth's visibility, plant resets) over 300 steps of random actions, and the learner's update
(the preset berry: batch 32 of 64 px frames, shared encoder, two Q heads, random shift) over 100 batches.

    python step_costs.py DETECTOR [--threads 1]
"""
import argparse
import time

import numpy as np
import torch

ap = argparse.ArgumentParser()
ap.add_argument("detector")
ap.add_argument("--threads", type=int, default=1)
a = ap.parse_args()
torch.set_num_threads(a.threads)

import berryrl.env as E  # noqa: E402
from berryrl import ddpg  # noqa: E402
from berryrl.agent import Agent  # noqa: E402
from berryrl.replay import Replay  # noqa: E402

env = E.ViewpointEnv(a.detector, image_size=64, observe_confidence=True, oracle_size=320)
env.reset(seed=0)
T = {}


def timed(name, f):
    def g(*args, **kw):
        t = time.perf_counter()
        r = f(*args, **kw)
        T[name] = T.get(name, 0) + time.perf_counter() - t
        return r
    return g


env.scene.render = timed("render (gl, 320 px)", env.scene.render)
type(env.oracle).__call__ = timed("oracle (detector, 320 px)", type(env.oracle).__call__)
E.berry_visibility = timed("truth's visibility (info)", E.berry_visibility)
env.reset = timed("reset (a new plant)", env.reset)
rng = np.random.default_rng(0)
t0 = time.perf_counter()
for _ in range(300):
    *_, te, tr, _ = env.step(rng.uniform(-1, 1, 2))
    if te or tr:
        env.reset()
total = time.perf_counter() - t0
print(f"actor: environment step {1000 * total / 300:.1f} ms, of which "
      + ", ".join(f"{k} {1000 * v / 300:.1f}" for k, v in T.items()))

cfg = ddpg.preset("berry")
agent = Agent(cfg, (64, 64, 3), 4, "cpu", 0)
rp = Replay(5000, (64, 64, 3), 4, 1, 0)


def obs():
    return {"image": rng.integers(0, 255, (64, 64, 3), dtype=np.uint8), "joints": rng.uniform(-1, 1, 4).astype(np.float32)}


rp.start_episode(obs())
for i in range(2000):
    rp.add(rng.uniform(-1, 1, 2).astype(np.float32), -0.1, obs(), False, i % 50 == 49)
    if i % 50 == 49:
        rp.start_episode(obs())
for _ in range(5):
    agent.update(rp.sample(32, cfg.n_step, cfg.gamma))
ts = {"sample": 0.0, "update": 0.0, "act": 0.0}
for _ in range(100):
    t = time.perf_counter(); b = rp.sample(32, cfg.n_step, cfg.gamma); ts["sample"] += time.perf_counter() - t
    t = time.perf_counter(); agent.update(b); ts["update"] += time.perf_counter() - t
    o = obs(); t = time.perf_counter(); agent.act(o); ts["act"] += time.perf_counter() - t
print("learner: " + ", ".join(f"{k} {1000 * v / 100:.1f} ms" for k, v in ts.items()) + f" (torch threads {a.threads})")
