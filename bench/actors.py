"""Benchmark of berryrl's experience sources (not a test): training steps/s with 1 and N actors.

    python bench/actors.py [--detector runs/paper-tiny05/best.pt] [--oracle-size 256] [--actors 1,2]
                           [--steps 600] [--repeats 3] [--modes serial,parallel] [--before CHECKOUT]

Each configuration is a real ``ddpg.train`` run (the modern preset, 64 px observations with the
oracle's confidence, one update per environment step after a 100-step warm-up), measured side by side
in this run, each repeated, the median printed:

* ``serial``: this process steps the N environments together (one batched oracle call for all of
  them: ``env.step_many``), then learns: one process, deterministic;
* ``parallel``: N actor processes and the learner.

With ``--before`` (another checkout of berry, e.g. ``git worktree add /tmp/before <commit>``), each
configuration runs again on that checkout's code, in turn with this one's; every run is then its own
process, and the ratio column compares each configuration with itself before.

Steps/s are environment steps per second of the run's wall time after the warm-up (the updates are
included: the update ratio is exact in every configuration). Without --detector the truth oracle
rewards, rendered at 128 px; with it, the detector at its input size (or --oracle-size).
"""

from __future__ import annotations

import argparse
import csv
import functools
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WARMUP = 100


def _code() -> Path:
    """The checkout whose code this process runs: ``--code`` (a run of ``--before``), else this one."""
    return Path(sys.argv[sys.argv.index("--code") + 1]) if "--code" in sys.argv else ROOT


sys.path.insert(0, str(_code()))
from berryrl import ddpg  # noqa: E402
from berryrl.env import ViewpointEnv  # noqa: E402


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
    ap.add_argument("--modes", default="serial,parallel", help="experience sources to time")
    ap.add_argument("--before", default=None, help="another checkout of berry, timed beside this one")
    ap.add_argument("--code", default=None, help=argparse.SUPPRESS)  # a run of one checkout's code
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # MODE,N: one run, its steps/s printed
    args = ap.parse_args()
    oracle = args.detector or "truth"
    opts = dict(image_size=64, observe_confidence=True, max_steps=args.max_steps)
    if args.detector:
        opts["oracle_size"] = args.oracle_size
    else:
        opts["render_size"] = 128
    make_env = functools.partial(ViewpointEnv, oracle, **opts)
    if args.one:
        mode, n = args.one.split(",")
        print(steps_per_s(make_env, args.steps, mode == "parallel", int(n)))
        return
    counts = [int(x) for x in args.actors.split(",")]
    modes = args.modes.split(",")
    codes = [("this", None)] + ([("before", args.before)] if args.before else [])
    print(f"oracle {oracle}{f' at {args.oracle_size} px' if args.oracle_size else ''}; {args.steps} steps a run, "
          f"median of {args.repeats}" + (f"; before: {args.before}" if args.before else ""))
    results = {}
    for r in range(args.repeats):  # interleaved, so that drifts of the machine hit every configuration alike
        for mode in modes:
            for n in counts:
                for code, path in codes:
                    results.setdefault((code, mode, n), []).append(
                        steps_per_s(make_env, args.steps, mode == "parallel", n) if path is None and not args.before
                        else _in_process(path or str(ROOT), mode, n))
    base = statistics.median(results[("this", modes[0], counts[0])])
    against = "vs before" if args.before else f"vs {modes[0]} x{counts[0]}"
    print(f"{'code':<7} {'source':<10} {'actors':>6} {'steps/s':>9} {against:>14}")
    for (code, mode, n), v in results.items():
        m = statistics.median(v)
        ref = statistics.median(results[("before", mode, n)]) if args.before else base
        print(f"{code:<7} {mode:<10} {n:>6} {m:>9.1f} {m / ref:>13.2f}x   (runs: {', '.join(f'{x:.1f}' for x in v)})")


def _in_process(code: str, mode: str, n: int) -> float:
    """One run of ``code``'s checkout in a process of its own (the same arguments, ``--one MODE,N``)."""
    argv = list(sys.argv[1:])
    for flag in ("--before", "--repeats", "--actors", "--modes"):
        if flag in argv:
            i = argv.index(flag)
            del argv[i:i + 2]
    out = subprocess.run([sys.executable, __file__, *argv, "--code", code, "--one", f"{mode},{n}"],
                         check=True, capture_output=True, text=True).stdout
    return float(out.strip().splitlines()[-1])


if __name__ == "__main__":
    main()
