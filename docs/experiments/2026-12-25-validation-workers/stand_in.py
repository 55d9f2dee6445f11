"""The timing stand-in for the cpu scale's reward oracle: a yolov2-tiny x0.5 detector (the architecture
of `berrydet train --config yolov2 --width 0.5`) with its seeded initial weights, untrained. Its frames
cost what the trained oracle's cost; it rewards no view, so every episode runs its 100 steps (the
validations of an early checkpoint).

    python stand_in.py OUT.pt
"""
import sys

import torch

from berrydet.checkpoint import save_checkpoint
from berrydet.model import YOLO

torch.manual_seed(0)
save_checkpoint(sys.argv[1], YOLO("yolov2-tiny", 2, width=0.5).eval(), 416, ["unripe", "ripe"], [1, 2])
