"""The region loss with --box-bins 16 of two checkouts of berry on one batch: the same loss and gradients,
and the time of its forward and backward (median of 5, one thread), a 416 px batch of 16 at stride 8.

    python loss_time.py OLD_CHECKOUT NEW_CHECKOUT      # e.g. git worktree add /tmp/old 2a037db
"""
import sys
import time

import torch

torch.set_num_threads(1)


def load(path):
    for m in list(sys.modules):
        if m.startswith("berrydet"):
            del sys.modules[m]
    sys.path.insert(0, path)
    import berrydet.loss as L
    sys.path.pop(0)
    return L


A = torch.tensor([[0.95, 0.89], [1.48, 1.43], [2.34, 2.26], [3.52, 3.33], [5.28, 5.15]])  # the run's anchors
g = torch.Generator().manual_seed(0)
xy = torch.rand(16 * 12, 2, generator=g) * 380
raw0 = torch.randn(16, 5, 52, 52, 4 * 16 + 3, generator=g) * 0.5
res = {}
for path in sys.argv[1:3]:
    L = load(path)
    t = L.Targets(torch.cat([xy, xy + 8 + torch.rand(16 * 12, 2, generator=torch.Generator().manual_seed(1)) * 30], 1),
                  torch.randint(0, 2, (16 * 12,), generator=torch.Generator().manual_seed(2)),
                  torch.arange(16).repeat_interleave(12), torch.zeros(16 * 12, dtype=torch.bool))
    cfg = L.LossConfig(box_loss="ciou", positive_iou=0.35)
    ts = []
    for _ in range(5):
        raw = raw0.clone().requires_grad_(True)
        t0 = time.perf_counter()
        loss, terms = L.region_loss(raw, t, A, cfg=cfg, stride=8, box_bins=16)
        loss.backward()
        ts.append(time.perf_counter() - t0)
    res[path] = (loss.detach(), raw.grad.clone(), sorted(ts)[2])
    print(f"{path}: loss {float(loss.detach()):.6f}, forward + backward {sorted(ts)[2] * 1000:.0f} ms")
(a, ga, ta), (b, gb, tb) = res.values()
print(f"loss difference {float(a - b)}, largest gradient difference {float((ga - gb).abs().max())}, "
      f"time new / old {tb / ta:.2f}")
