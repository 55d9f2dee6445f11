"""Median time of a training step (forward, the default config's loss, backward) of the default model
with and without --box-bins 16, random 416 px frames with 6 boxes each, batch 16, the code at REPO.

    python step_time.py REPO [THREADS]
"""
import statistics as st
import sys
import time

sys.path.insert(0, sys.argv[1])
import torch  # noqa: E402

from berrydet.loss import LossConfig, Targets, region_loss  # noqa: E402
from berrydet.model import YOLO  # noqa: E402

torch.set_num_threads(int(sys.argv[2]) if len(sys.argv) > 2 else 2)
torch.manual_seed(0)
img = 416
x = torch.rand(16, 3, img, img).contiguous(memory_format=torch.channels_last)
xy = torch.rand(96, 2) * (img - 40)
t = Targets(torch.cat([xy, xy + 20 + torch.rand(96, 2) * 20], 1), torch.randint(0, 2, (96,)),
            torch.arange(16).repeat_interleave(6), torch.zeros(96, dtype=torch.bool))
cfg = LossConfig(box_loss="ciou", positive_iou=0.35)
out = []
for bins in (0, 16):
    torch.manual_seed(0)
    m = YOLO("yolov2-tiny-s8", 2, width=0.5, head="decoupled", box_bins=bins).to(memory_format=torch.channels_last).train()
    ts = []
    for i in range(6):
        t0 = time.perf_counter()
        loss, _ = region_loss(m(x), t, m.anchors, cfg=cfg, stride=m.stride, box_bins=bins)
        m.zero_grad()
        loss.backward()
        ts.append(time.perf_counter() - t0)
    out.append(f"bins {bins}: {1000 * st.median(ts[1:]):.0f} ms, loss {float(loss.detach()):.6f}")
print(sys.argv[1], "|", " | ".join(out))
