"""Print the first N training steps' losses of the reproduce detector command (then stop)."""
import sys, time
import torch
import berrydet.train as T
from berrydet.config import TrainConfig
N = int(sys.argv[1])
orig, count, t0 = T.region_loss, [0], [time.perf_counter()]
def sha(t):
    import hashlib
    return hashlib.sha256(t.detach().contiguous().cpu().numpy().tobytes()).hexdigest()[:16]
def probe(*a, **k):
    loss, terms = orig(*a, **k)
    count[0] += 1
    if count[0] == 1:  # what step 1's loss is made of: the forward's output, the targets, the anchors
        raw, tg, anchors = a[0], a[1], a[2]
        print("step 1: output", sha(raw), repr(float(raw.double().sum())), "| target boxes", sha(tg.boxes),
              "| anchors", sha(torch.as_tensor(anchors)), flush=True)
    print(count[0], repr(float(loss.detach())), f"{time.perf_counter() - t0[0]:.1f}s", flush=True)
    if count[0] >= N:
        raise SystemExit(0)
    return loss, terms
T.region_loss = probe
cfg = TrainConfig.named("yolov2", data="dataset", out="/tmp/probe-det", width=0.5, epochs=6, precision="fp32")
T.train(cfg, progress=False, log=lambda *a, **k: None)
