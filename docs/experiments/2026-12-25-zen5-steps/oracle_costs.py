"""The reward oracle's forward pass (a berrydet Detector at 320 px, letterbox and NMS included) in fp32 and in
bf16 (``Detector(precision="bf16")``, autocast), for batches of 1 and 8 frames, at one torch thread (what an
actor process has on 2 cores): the median of 15 timed calls after 3 untimed ones, ms a frame.

    python oracle_costs.py DETECTOR
"""
import sys
import time

import numpy as np
import torch

from berrydet import Detector

torch.set_num_threads(1)
rng = np.random.default_rng(0)
frames = [rng.integers(0, 255, (320, 320, 3), dtype=np.uint8) for _ in range(8)]
got = {}
for precision in ("fp32", "bf16"):
    d = Detector.load(sys.argv[1], img_size=320, precision=precision)
    for batch in (1, 8):
        for _ in range(3):
            d.detect(frames[:batch])
        times = []
        for _ in range(15):
            t = time.perf_counter()
            d.detect(frames[:batch])
            times.append(time.perf_counter() - t)
        got[precision, batch] = 1000 * float(np.median(times)) / batch
        print(f"{precision} batch {batch}: {got[precision, batch]:.2f} ms a frame")
print(f"bf16 / fp32: batch 1 {got['bf16', 1] / got['fp32', 1]:.2f}, batch 8 {got['bf16', 8] / got['fp32', 8]:.2f}; "
      f"batch 8 / batch 1: fp32 {got['fp32', 8] / got['fp32', 1]:.2f}, bf16 {got['bf16', 8] / got['bf16', 1]:.2f}")
