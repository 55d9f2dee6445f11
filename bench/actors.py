"""Benchmark of berryrl's experience sources (not a test): training steps/s with 1 and N actors.

    python bench/actors.py [--detector runs/paper-tiny05/best.pt] [--oracle-size 256] [--actors 1,2]
                           [--steps 600] [--repeats 3]

Each configuration is a real ``ddpg.train`` run (the modern preset, 64 px observations with the
oracle's confidence, one update per environment step after a 100-step warm-up), measured side by side
in this run, each repeated, the median printed:

* ``serial``: this process steps the N environments together (one batched oracle call for all of
  them: ``env.step_many``), then learns: one process, deterministic;
* ``parallel``: N actor processes and the learner.

Steps/s are environment steps per second of the run's wall time after the warm-up (the updates are
included: the update ratio is exact in every configuration). Without --detector the truth oracle
rewards, rendered at 128 px; with it, the detector at its input size (or --oracle-size).
"""

from __future__ import annotations

import argparse
import csv
import functools
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from berryrl import ddpg  # noqa: E402
from berryrl.env import ViewpointEnv  # noqa: E402

WARMUP = 100


def steps_per_s(make_env, steps: int, parallel: bool, actors: int) -> float:
    """Steps/s after the warm-up, from the run's progress.csv (wall time per episode end)."""
    cfg = ddpg.preset("modern", warmup=WARMUP)
    with tempfile.TemporaryDirectory() as d:
        ddpg.train(make_env, cfg, steps, d, seed=0, parallel=parallel, actors=actors, checkpoint_every=10 ** 9,
                   validate_episodes=0, progress=False)
        rows = list(csv.DictReader(open(Path(d) / "progress.csv")))
    rows = [r for r in rows if int(r["step"]) > WARMUP]
    if len(rows) < 2:
        raise SystemExit("too few episodes after the warm-up: raise --steps")
    a, b = rows[0], rows[-1]
    return (int(b["step"]) - int(a["step"])) / (float(b["wall"]) - float(a["wall"]))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--detector", default=None)
    ap.add_argument("--oracle-size", type=int, default=None)
    ap.add_argument("--actors", default="1,2")
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--max-steps", type=int, default=25, help="training episode length (more episode ends to time)")
    args = ap.parse_args()
    oracle = args.detector or "truth"
    opts = dict(image_size=64, observe_confidence=True, max_steps=args.max_steps)
    if args.detector:
        opts["oracle_size"] = args.oracle_size
    else:
        opts["render_size"] = 128
    make_env = functools.partial(ViewpointEnv, oracle, **opts)
    counts = [int(x) for x in args.actors.split(",")]
    print(f"oracle {oracle}{f' at {args.oracle_size} px' if args.oracle_size else ''}; {args.steps} steps a run, "
          f"median of {args.repeats}")
    results = {}
    for r in range(args.repeats):  # interleaved, so that drifts of the machine hit every configuration alike
        for mode in ("serial", "parallel"):
            for n in counts:
                results.setdefault((mode, n), []).append(steps_per_s(make_env, args.steps, mode == "parallel", n))
    base = statistics.median(results[("serial", counts[0])])
    print(f"{'source':<10} {'actors':>6} {'steps/s':>9} {'vs serial x' + str(counts[0]):>14}")
    for (mode, n), v in results.items():
        m = statistics.median(v)
        print(f"{mode:<10} {n:>6} {m:>9.1f} {m / base:>13.2f}x   (runs: {', '.join(f'{x:.1f}' for x in v)})")


if __name__ == "__main__":
    main()
