"""Benchmark of berrydet training (not a test): images/s of the whole training loop — data loading,
JPEG decode and augmentation in DataLoader workers, forward, region loss, backward, optimiser and EMA
steps — as ``berrydet train`` runs it, side by side in one run.

    python bench/train.py DATA [--images 480] [--repeats 3] [--precisions fp32,auto] [--before CHECKOUT]
                          [--config berry] [--before-config NAME] [--workers 2]

DATA is a berrydet dataset (e.g. ``datasets/paper``); its first ``--images`` training images (and 16
validation images, which the figure leaves out) make a one-epoch run per variant in a temporary folder.
Variants: this checkout at each ``--precision`` (fp32: no autocast; auto: bf16 on a CPU with native
bf16, fp16 on CUDA) and, with ``--before``, another checkout of berry (e.g. ``git worktree add
/tmp/before <commit>``) at its own defaults of ``--before-config`` (default: ``--config``; a config's
name there may differ: the stride-16 model is ``berry-s16`` here and was ``berry`` before 2026-12-18). Each variant runs as its own process, in turn (A B C A B C
...), so a drift of the machine's speed spreads over all; the figure is the run's ``img_s``
(``results.csv``: training images over the epoch's training time). Prints each variant's median and its
ratio to the first variant's.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

RUN = """
import sys
from berrydet.config import TrainConfig
from berrydet.train import train
kw = dict(data=sys.argv[1], out=sys.argv[2], epochs=1, workers=int(sys.argv[4]), tensorboard=False)
if sys.argv[5] != "-":
    kw["precision"] = sys.argv[5]
train(TrainConfig.named(sys.argv[3], **kw), progress=False, log=lambda *a, **k: None)
"""


def subset(data: Path, out: Path, n_train: int, n_val: int = 16) -> None:
    """A dataset folder with the first images of ``data``'s train and val splits (the images linked)."""
    for split, n in (("train", n_train), ("val", n_val)):
        doc = json.loads((data / "annotations" / f"instances_{split}.json").read_text())
        doc["images"] = doc["images"][:n]
        ids = {im["id"] for im in doc["images"]}
        doc["annotations"] = [a for a in doc["annotations"] if a["image_id"] in ids]
        (out / "annotations").mkdir(parents=True, exist_ok=True)
        (out / "annotations" / f"instances_{split}.json").write_text(json.dumps(doc))
        (out / "images").mkdir(exist_ok=True)
        os.symlink((data / "images" / split).resolve(), out / "images" / split)


def run_once(checkout: Path, data: Path, out: Path, config: str, workers: int, precision: str | None) -> float:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    subprocess.run([sys.executable, "-c", RUN, str(data), str(out), config, str(workers), precision or "-"],
                   check=True, env=env, cwd=checkout)
    with open(out / "results.csv", newline="") as f:
        return float(next(csv.DictReader(f))["img_s"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", type=Path)
    ap.add_argument("--images", type=int, default=480, help="training images of the one-epoch runs")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--precisions", default="fp32,auto", help="this checkout's variants, comma-separated")
    ap.add_argument("--before", type=Path, default=None, help="another checkout of berry, run at its defaults")
    ap.add_argument("--config", default="berry")
    ap.add_argument("--before-config", default=None, help="the --before checkout's name of the config")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    variants = [(f"this checkout, --precision {p}", ROOT, p, args.config) for p in args.precisions.split(",") if p]
    if args.before:
        variants.insert(0, (f"{args.before} (its defaults)", args.before.resolve(), None,
                            args.before_config or args.config))
    figures: dict[str, list[float]] = {name: [] for name, *_ in variants}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        subset(args.data.resolve(), data, args.images)
        for r in range(args.repeats):
            for k, (name, checkout, precision, config) in enumerate(variants):
                figures[name].append(run_once(checkout, data, Path(tmp) / f"run{r}_{k}", config, args.workers,
                                              precision))
                print(f"  repeat {r + 1}, {name}: {figures[name][-1]:.2f} img/s", flush=True)
    import torch

    print(f"berrydet training, config {args.config}, {args.images} images of {args.data} a run, "
          f"{args.workers} workers, torch {torch.__version__}, {os.cpu_count()} CPUs; medians of {args.repeats}")
    print("| variant | img/s (median) | min - max | ratio to the first |")
    print("|---|---|---|---|")
    base = statistics.median(figures[variants[0][0]])
    for name, *_ in variants:
        v = figures[name]
        print(f"| {name} | {statistics.median(v):.2f} | {min(v):.2f} - {max(v):.2f} | "
              f"{statistics.median(v) / base:.2f}x |")


if __name__ == "__main__":
    main()
