"""Benchmark of berryrl (not a test): environment steps/s per renderer and oracle, DDPG updates/s, replay bytes.

    python bench/env.py [--steps 200] [--detector runs/paper-tiny05/best.pt] [--renderers gl,tiny]

On this machine (one process, torch threads as set by --threads), prints medians measured in this run:
* environment steps/s for each renderer (gl: OpenGL on headless EGL; tiny: pybullet's TinyRenderer),
  side by side (render + oracle + resize, a fixed in-J action pattern, resets included at the
  episode rate of 100-step episodes) with the truth oracle at several render/observation sizes, and
  with the detector oracle (the frame rendered at the detector's input size). Without --detector a
  yolov2-tiny x0.5 at 416 px with random weights stands in: the same cost as a trained one;
* DDPG updates/s for each preset at each observation size (batch as the preset's);
* replay bytes per stored transition (frames once, uint8) at each observation size.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from berryrl.ddpg import Agent, preset  # noqa: E402
from berryrl.replay import Replay  # noqa: E402
from berryrl.env import ViewpointEnv  # noqa: E402


def env_steps_per_s(oracle, steps: int, **opts) -> float:
    env = ViewpointEnv(oracle, **opts)
    env.reset(seed=0)
    for _ in range(3):
        env.step([0.3, 0.6])
    rates = []
    done = 0
    t = 0
    while done < steps:
        n = min(50, steps - done)
        t0 = time.perf_counter()
        for _ in range(n):
            t += 1
            if t % 100 == 0:
                env.reset()
            _, _, term, trunc, _ = env.step([0.5 * np.sin(t / 7), 0.6 if env.unwrapped.phi < 1.0 else -0.6])
            if term:
                env.reset()
        rates.append(n / (time.perf_counter() - t0))
        done += n
    env.close()
    return statistics.median(rates)


def updates_per_s(name: str, size: int, repeats: int) -> float:
    cfg = preset(name)
    agent = Agent(cfg, (size, size, 3), 3)
    rp = Replay(2000, (size, size, 3), 3)
    rng = np.random.default_rng(0)
    rp.start_episode({"image": rng.integers(0, 256, (size, size, 3), dtype=np.uint8), "joints": np.zeros(3, np.float32)})
    for t in range(300):
        rp.add(np.zeros(2), -0.1, {"image": rng.integers(0, 256, (size, size, 3), dtype=np.uint8),
                                   "joints": np.zeros(3, np.float32)}, False, t % 100 == 99)
    for _ in range(3):
        agent.update(rp.sample(cfg.batch, cfg.n_step))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        agent.update(rp.sample(cfg.batch, cfg.n_step))
        ts.append(time.perf_counter() - t0)
    return 1.0 / statistics.median(ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200, help="environment steps per configuration")
    ap.add_argument("--updates", type=int, default=20, help="timed updates per configuration")
    ap.add_argument("--detector", default=None, help="berrydet checkpoint (default: random-weight tiny x0.5 @ 416)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the learner's share of 2 cores: 1)")
    ap.add_argument("--renderers", default="gl,tiny", help="comma-separated renderers to measure")
    ap.add_argument("--no-ddpg", action="store_true", help="environment rows only")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    det = a.detector
    if det is None:
        from berrydet.checkpoint import save_checkpoint
        from berrydet.model import YOLO

        det = str(Path(tempfile.mkdtemp()) / "random-tiny05.pt")
        torch.manual_seed(0)
        save_checkpoint(det, YOLO("yolov2-tiny", 2, width=0.5).eval(), 416, ["unripe", "ripe"], [1, 2])
    print(f"torch threads: {a.threads}; {a.steps} environment steps, {a.updates} updates per row (medians)\n")
    renderers = [r.strip() for r in a.renderers.split(",") if r.strip()]
    print("| oracle | render px | observation px | " + " | ".join(f"{r} steps/s" for r in renderers)
          + (" | gl / tiny |" if renderers == ["gl", "tiny"] else " |"))
    print("|---|---|---|" + "---|" * (len(renderers) + (renderers == ["gl", "tiny"])))
    rows = [("truth", 64, 32), ("truth", 128, 64), ("truth", 256, 256), ("truth", 416, 256)]
    rows += [(det, None, o) for o in (64, 256)]
    for oracle, r, o in rows:
        extra = {"render_size": r} if r else {}
        sps = [env_steps_per_s(oracle, a.steps, image_size=o, renderer=ren, **extra) for ren in renderers]
        name = "truth" if oracle == "truth" else f"detector ({Path(det).name})"
        line = f"| {name} | {r or 416} | {o} | " + " | ".join(f"{x:.1f}" for x in sps)
        print(line + (f" | {sps[0] / sps[1]:.2f}x |" if renderers == ["gl", "tiny"] else " |"))
    if a.no_ddpg:
        return
    print("\n| preset | observation px | batch | updates/s | ms/update |")
    print("|---|---|---|---|---|")
    for name in ("paper", "modern"):
        for size in (64, 128, 256):
            ups = updates_per_s(name, size, a.updates)
            print(f"| {name} | {size} | {preset(name).batch} | {ups:.1f} | {1000 / ups:.1f} |")
    print("\n| observation px | replay bytes / transition | 100k transitions |")
    print("|---|---|---|")
    for size in (64, 128, 256):
        rp = Replay(10_000, (size, size, 3), 3)  # zeros: not touched, so not resident
        b = rp.bytes_per_transition
        print(f"| {size} | {b:,.0f} | {b * 1e5 / 2 ** 30:.2f} GiB |")


if __name__ == "__main__":
    main()
