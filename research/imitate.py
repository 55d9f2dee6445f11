"""Can an actor aim its first move from the observation alone? Behaviour cloning on planner
demonstrations, judged on plants it never saw (a measurement, not a test).

    python -m research.imitate runs/x/demos.npz [--updates 4000] [--holdout 10] [--episodes 20] [--seed 0]

Reads the demonstrations ``berryrl train --demos N`` planned (``OUT/demos.npz``), holds out every
``--holdout``-th plant, and fits the paper's actor (its own encoder, random-shift augmentation) to the
demonstrated actions by mean squared error. Prints, on the held-out plants' first moves that are not
"stay": the mean cosine between the cloned and the planner's move, beside that of the best constant
move (the mean demonstrated move); then the cloned actor's episodes on ``--episodes`` validation plants
(truth oracle; return, steps to the first reward, ``berryrl.episode``). A cosine no better than the
constant's means the observation does not tell the actor where the nearest reward lies, at this amount
of data.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m research.imitate", description=__doc__.split("\n\n")[0])
    p.add_argument("demos")
    p.add_argument("--updates", type=int, default=4000)
    p.add_argument("--holdout", type=int, default=10)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)

    import torch
    import torch.nn.functional as F

    from berryrl import demos as D
    from berryrl.env import VALID_PLANT_BASE, ViewpointEnv, rollout
    from berryrl.errors import RLError
    from berryrl.networks import Actor, random_shift, to_tensor_images

    try:
        demos = D.load(a.demos)
        opts = {k: v for k, v in D.planned_env_options(a.demos).items() if k != "oracle"}
    except RLError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    X, J, A, P, first = [], [], [], [], []
    for i, d in enumerate(demos):
        o = d.start
        for t, (act, _, nxt, _, _) in enumerate(d.steps):
            X.append(o["image"]), J.append(o["joints"]), A.append(act), P.append(i), first.append(t == 0)
            o = nxt
    X, J, A = np.stack(X), np.stack(J).astype(np.float32), np.stack(A)
    held = np.array(P) % a.holdout == 0
    tr = np.flatnonzero(~held)
    probe = np.flatnonzero(held & np.array(first) & (np.abs(A).sum(1) > 0))
    if a.holdout < 2 or not len(tr) or a.updates < 1:
        print("error: --holdout must be >= 2 and leave plants to fit on, --updates >= 1", file=sys.stderr)
        sys.exit(2)
    print(f"{len(demos)} demonstrations, {len(X)} transitions; {len(probe)} held-out first moves that are not 'stay'")
    torch.manual_seed(a.seed)
    s = X.shape[1]
    actor = Actor(X.shape[3], s, J.shape[1])
    opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    gen = torch.Generator().manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    t0 = time.perf_counter()
    for _ in range(a.updates):
        i = rng.choice(tr, 64)
        img = random_shift(to_tensor_images(X[i], "cpu"), max(1, s // 32), gen)
        loss = F.mse_loss(actor(img, torch.from_numpy(J[i])), torch.from_numpy(A[i]))
        opt.zero_grad()
        loss.backward()
        opt.step()
    actor.eval()

    def cos(u, v):
        return (u * v).sum(1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1) + 1e-9)

    with torch.no_grad():
        cloned = actor(to_tensor_images(X[probe], "cpu"), torch.from_numpy(J[probe])).numpy()
    mean_move = A[tr][np.abs(A[tr]).sum(1) > 0].mean(0)
    print(f"fit: {a.updates} updates in {time.perf_counter() - t0:.0f} s, final batch loss {float(loss.detach()):.4f}")
    print(f"held-out first moves: cos(cloned, planner) {cos(cloned, A[probe]).mean():.3f}; "
          f"cos(constant mean move ({mean_move[0]:+.2f}, {mean_move[1]:+.2f}), planner) "
          f"{cos(np.tile(mean_move, (len(probe), 1)), A[probe]).mean():.3f}")
    env = ViewpointEnv("truth", **{**opts, "max_steps": 100})

    def act(obs, info):
        with torch.no_grad():
            return actor(to_tensor_images(obs["image"][None], "cpu"), torch.from_numpy(obs["joints"][None]))[0].numpy()

    eps = [rollout(env, act, k, VALID_PLANT_BASE + k, trajectory=False) for k in range(a.episodes)]
    got = [e.first_reward for e in eps if e.first_reward > 0]  # Episode.first_reward: -1 without a rewarded step
    print(f"cloned actor on {a.episodes} validation plants: return {np.mean([e.ret for e in eps]):.2f}, "
          f"steps to first reward {np.mean(got) if got else float('nan'):.2f}, without one {1 - len(got) / a.episodes:.0%}")
    env.close()


if __name__ == "__main__":
    main()
