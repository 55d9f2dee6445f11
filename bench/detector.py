"""Benchmark of berrydet (not a test): oracle latency, batch throughput, training images/s.

    python bench/detector.py [--img 416] [--repeats 20]

For each model and width shipped (yolov2-tiny at widths 0.25, 0.5, 1.0; yolov2 at 0.5, 1.0), on this
machine's CPU (or CUDA when present), prints one table of medians measured in this run:
* oracle latency per 416 px frame, one frame a call, including letterbox, decode and the maximum over
  cells (``Detector.max_confidence``) and, separately, with NMS (``Detector.detect``); target <= 33 ms;
* batch throughput of ``max_confidence`` on 16 frames (frames/s);
* training images/s: forward, region loss, backward and an optimiser step on batches of 16 random
  frames with 6 boxes each (data loading excluded).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from berrydet.detector import Detector  # noqa: E402
from berrydet.loss import Targets, region_loss  # noqa: E402
from berrydet.model import YOLO  # noqa: E402
from berrydet.train import pick_device  # noqa: E402

CONFIGS = [("yolov2-tiny", 0.25), ("yolov2-tiny", 0.5), ("yolov2-tiny", 1.0), ("yolov2", 0.5), ("yolov2", 1.0)]


def _median_ms(fn, repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1000 * statistics.median(ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--img", type=int, default=416)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--device", default=None)
    args = ap.parse_args()
    device = pick_device(args.device)
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (args.img, args.img, 3), dtype=np.uint8)
    frames = [rng.integers(0, 255, (args.img, args.img, 3), dtype=np.uint8) for _ in range(16)]
    rows = []
    for name, width in CONFIGS:
        model = YOLO(name, 2, width=width)
        det = Detector(model, args.img, ["unripe", "ripe"], device=device)
        params = sum(p.numel() for p in model.parameters()) / 1e6
        oracle = _median_ms(lambda: det.max_confidence([frame]), args.repeats)
        detect = _median_ms(lambda: det.detect([frame]), args.repeats)
        batch = _median_ms(lambda: det.max_confidence(frames), max(3, args.repeats // 4), warmup=1)
        # training step
        train_model = YOLO(name, 2, width=width).to(device).train()
        opt = torch.optim.AdamW(train_model.parameters(), 1e-3)
        x = torch.rand(16, 3, args.img, args.img, device=device)
        xy = torch.rand(96, 2) * (args.img - 40)
        t = Targets(torch.cat([xy, xy + 20 + torch.rand(96, 2) * 20], 1), torch.randint(0, 2, (96,)),
                    torch.arange(16).repeat_interleave(6), torch.zeros(96, dtype=torch.bool)).to(device)

        def step():
            loss, _ = region_loss(train_model(x), t, train_model.anchors)
            opt.zero_grad()
            loss.backward()
            opt.step()

        train_ms = _median_ms(step, max(3, args.repeats // 5), warmup=1)
        rows.append((f"{name} x{width}", f"{params:.2f}", f"{oracle:.1f}", f"{detect:.1f}", f"{16000 / batch:.1f}",
                     f"{16000 / train_ms:.1f}"))
    print(f"berrydet benchmark: {args.img} px, device {device}, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads; medians of {args.repeats} calls")
    head = ("model", "params (M)", "oracle ms/frame", "detect+NMS ms/frame", "batch-16 frames/s", "train img/s")
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print("target: oracle <= 33 ms a 416 px frame (>= 30 FPS, the paper's figure on a Tesla K80)")


if __name__ == "__main__":
    main()
