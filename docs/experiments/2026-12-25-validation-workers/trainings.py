"""Wall time of `berryrl train` with --validation-workers 0 and 1, in turn, each its own process.

    python trainings.py DETECTOR OUT [--rounds 2] [--steps 4000]

Each run: the preset berry rewarded by DETECTOR at 320 px, --warmup 2000, a checkpoint every 500 steps
with a validation on the 30 validation plants after the warm-up (at steps 2500, 3000, 3500, 4000), one
actor process beside the learner (the default). Prints each run's wall time and its validations'
mean returns (validation.csv).
"""
import argparse
import csv
import statistics
import subprocess
import sys
import time
from pathlib import Path

ap = argparse.ArgumentParser()
ap.add_argument("detector")
ap.add_argument("out")
ap.add_argument("--rounds", type=int, default=2)
ap.add_argument("--steps", type=int, default=4000)
a = ap.parse_args()
wall = {0: [], 1: []}
for r in range(a.rounds):
    for w in (0, 1):
        out = Path(a.out) / f"w{w}-r{r}"
        cmd = [sys.executable, "-m", "berryrl", "train", "--detector", a.detector, "--oracle-size", "320",
               "--preset", "berry", "--steps", str(a.steps), "--warmup", "2000", "--checkpoint-every", "500",
               "--validate-episodes", "30", "--validation-workers", str(w), "--seed", "0", "--quiet",
               "--out", str(out)]
        t = time.perf_counter()
        subprocess.run(cmd, check=True)
        s = time.perf_counter() - t
        wall[w].append(s)
        rows = list(csv.DictReader(open(out / "validation.csv")))
        print(f"round {r} workers {w}: {s:.1f} s; validations "
              + ", ".join(f"{row['step']}: {float(row['mean_return']):.3f}" for row in rows), flush=True)
m0, m1 = statistics.median(wall[0]), statistics.median(wall[1])
print(f"median wall: workers 0 {m0:.1f} s, workers 1 {m1:.1f} s: {m0 / m1:.3f}x")
