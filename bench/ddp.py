"""Benchmark of berrydet's data-parallel training (not a test): seconds per epoch, 1 process against N.

    python bench/ddp.py DATA [--nproc 2] [--img 416] [--batch 16] [--epochs 1] [--repeats 3]

Each configuration is a real ``berrydet.train`` run on DATA's train split (yolov2-tiny x0.5, the
paper recipe's model), measured side by side in this run, each repeated, the median printed: one
process with ``--workers`` DataLoader workers, and N processes (``berrydet.launch.launch``,
gloo on a CPU, NCCL on GPUs) with the same global batch and ``workers // N`` workers each (at least
one), so both use the same number of loader processes. The figure is ``train_s`` of
``results.csv``: the training loop of an epoch, validation excluded.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from berrydet.config import TrainConfig  # noqa: E402
from berrydet.launch import launch  # noqa: E402
from berrydet.train import train  # noqa: E402


def epoch_seconds(cfg: TrainConfig, nproc: int) -> list[float]:
    if nproc == 1:
        train(cfg, progress=False, log=lambda *a: None)
    else:
        launch(cfg, nproc, progress=False)
    with open(Path(cfg.out) / "results.csv") as f:
        return [float(r["train_s"]) for r in csv.DictReader(f)]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data")
    ap.add_argument("--nproc", type=int, default=2)
    ap.add_argument("--img", type=int, default=416)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--epochs", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--device", default=None)
    args = ap.parse_args()
    times = {1: [], args.nproc: []}
    with tempfile.TemporaryDirectory() as d:
        for r in range(args.repeats):
            for n in times:  # alternated, so that drifts of the machine fall on both
                cfg = TrainConfig(data=args.data, out=f"{d}/n{n}-r{r}", model="yolov2-tiny", width=0.5, img=args.img,
                                  batch=args.batch, epochs=args.epochs, workers=max(1, args.workers // n),
                                  device=args.device, tensorboard=False)
                times[n] += epoch_seconds(cfg, n)
    one, many = statistics.median(times[1]), statistics.median(times[args.nproc])
    print(f"berrydet data-parallel benchmark: {args.data}, {args.img} px, global batch {args.batch}, "
          f"medians of {len(times[1])} epochs")
    print("| processes | s / epoch (median) | all epochs | ratio to 1 process |")
    print("|---|---|---|---|")
    for n, ts in times.items():
        m = statistics.median(ts)
        print(f"| {n} | {m:.1f} | {', '.join(f'{t:.1f}' for t in ts)} | {m / one:.2f} |")
    print(f"target: {args.nproc} processes not slower per epoch than 1 (ratio <= 1): {many / one:.2f}")


if __name__ == "__main__":
    main()
