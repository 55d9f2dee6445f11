"""The seconds each validation adds to a training run (trainings.py's runs): the gap in progress.csv's wall
time across the validation's step, less the run's median time a step over those steps; the validation
after the last logged episode is not counted. Prints one line a run.

    python validation_gaps.py RUNS_FOLDER
"""
import csv
import statistics
import sys
from pathlib import Path

for run in sorted(Path(sys.argv[1]).iterdir()):
    rows = list(csv.DictReader(open(run / "progress.csv")))
    st, w = [int(r["step"]) for r in rows], [float(r["wall"]) for r in rows]
    per = statistics.median((w[i] - w[i - 1]) / (st[i] - st[i - 1]) for i in range(1, len(rows)) if st[i] > st[i - 1])
    vals = [int(r["step"]) for r in csv.DictReader(open(run / "validation.csv"))]
    gaps = [w[i] - w[i - 1] - per * (st[i] - st[i - 1]) for v in vals for i in range(1, len(rows)) if st[i - 1] < v <= st[i]]
    print(f"{run.name}: median {1000 * per:.1f} ms a step; validations add " + ", ".join(f"{g:.1f}" for g in gaps)
          + f" s; last episode logged at {w[-1]:.1f} s")
