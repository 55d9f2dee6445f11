"""Benchmark of berrydet (not a test): oracle latency, batch throughput, training images/s, and the
same oracle exported to ONNX and run by onnxruntime.

    python bench/detector.py [--img 416] [--repeats 20] [--models yolov2-tiny:0.5,yolov2-tiny-s8:0.5:decoupled] [--no-onnx]
    python bench/detector.py --models yolov2-tiny-s8:0.5:decoupled,yolov2-tiny-s8:0.5:decoupled:16 --loss berry   # --box-bins 16

For each model and width shipped (yolov2-tiny at widths 0.25, 0.5, 1.0; yolov2 at 0.5, 1.0), on this
machine's CPU (or CUDA when present), prints one table of medians measured in this run:
* oracle latency per 416 px frame, one frame a call, including letterbox, decode and the maximum over
  cells (``Detector.max_confidence``) and, separately, with NMS (``Detector.detect``); target <= 33 ms;
  beside it, alternating call by call, the same oracle with its BatchNorms left unfolded (the
  ``Detector`` before ``berrydet.model.fused_for_inference``), and the ratio of the two times;
* batch throughput of ``max_confidence`` on 16 frames (frames/s);
* where ``--precision auto`` would use autocast (a CPU with native bf16, or CUDA), the same oracle and
  batch figures with the network under it (``Detector(precision="auto")``; the decode in fp32);
* training images/s: forward, region loss, backward and an optimiser step on batches of 16 random
  frames with 6 boxes each (data loading excluded; ``bench/train.py`` times the whole loop), channels-last,
  in fp32 and, where ``--precision auto`` would use it (a CPU with native bf16, or CUDA), autocast; the loss
  YOLOv2's (``--loss yolov2``, the default; a model with box_bins gets CIoU, which it needs) or the default
  config's (``--loss berry``: CIoU, positives at shape IoU 0.35);
* with onnxruntime installed (``pip install 'berry[onnx]'``), the same model exported (``berrydet
  export``, batch 1 and ``--dynamic-batch``) and loaded with ``Detector.load("x.onnx")``: oracle
  ms/frame, batch-16 frames/s, and the ratio of torch's time to onnxruntime's (> 1: onnxruntime faster).
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from berrydet.detector import Detector  # noqa: E402
from berrydet.loss import LossConfig, Targets, region_loss  # noqa: E402
from berrydet.model import YOLO  # noqa: E402
from berrydet.device import autocast_dtype, pick_device  # noqa: E402

CONFIGS = [("yolov2-tiny", 0.25), ("yolov2-tiny", 0.5), ("yolov2-tiny", 1.0), ("yolov2-tiny-s16", 0.5), ("yolov2", 0.5),
           ("yolov2", 1.0)]


def _paired_median_ms(fns, repeats: int, warmup: int = 3) -> list[float]:
    """Median ms of each of ``fns``, called in turn (one call of each per round): drifts of a noisy
    machine's speed fall on all of them alike."""
    for _ in range(warmup):
        for fn in fns:
            fn()
    ts = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t = time.perf_counter()
            fn()
            ts[k].append(time.perf_counter() - t)
    return [1000 * statistics.median(t) for t in ts]


def _median_ms(fn, repeats: int, warmup: int = 3) -> float:
    return _paired_median_ms([fn], repeats, warmup)[0]


def _onnx_figures(model, img: int, frame, frames, repeats: int) -> tuple[float, float]:
    """(oracle ms/frame at batch 1, batch-16 frames/s) of the model exported and run by onnxruntime."""
    from berrydet.checkpoint import save_checkpoint
    from berrydet.export import export_onnx

    with tempfile.TemporaryDirectory() as d:
        save_checkpoint(f"{d}/m.pt", model.eval(), img, ["unripe", "ripe"], [1, 2])
        export_onnx(f"{d}/m.pt", f"{d}/b1.onnx")
        export_onnx(f"{d}/m.pt", f"{d}/dyn.onnx", dynamic_batch=True)
        one, dyn = Detector.load(f"{d}/b1.onnx"), Detector.load(f"{d}/dyn.onnx")
        oracle = _median_ms(lambda: one.max_confidence([frame]), repeats)
        batch = _median_ms(lambda: dyn.max_confidence(frames), max(3, repeats // 4), warmup=1)
    return oracle, 16000 / batch


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--img", type=int, default=416)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--device", default=None)
    ap.add_argument("--models", default=None, help="name:width[:head[:box_bins]],... (default: every shipped "
                    "configuration, coupled heads, tx ty tw th boxes)")
    ap.add_argument("--no-onnx", action="store_true", help="leave onnxruntime out")
    ap.add_argument("--loss", choices=("yolov2", "berry"), default="yolov2",
                    help="the training step's loss: YOLOv2's, or the default config's (CIoU, positives at 0.35)")
    args = ap.parse_args()
    configs = [(n, w, "coupled", 0) for n, w in CONFIGS] if not args.models else \
        [(f[0], float(f[1]), f[2], int(f[3])) for f in (m.split(":") + ["coupled", "0"][len(m.split(":")) - 2:]
                                                        for m in args.models.split(","))]
    device = pick_device(args.device)
    with_onnx = not args.no_onnx and importlib.util.find_spec("onnxruntime") is not None
    half = autocast_dtype(device, "auto")  # what berrydet train's --precision auto runs at (None: fp32 only)
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (args.img, args.img, 3), dtype=np.uint8)
    frames = [rng.integers(0, 255, (args.img, args.img, 3), dtype=np.uint8) for _ in range(16)]
    rows = []
    for name, width, kind, bins in configs:
        torch.manual_seed(0)
        model = YOLO(name, 2, width=width, head=kind, box_bins=bins)
        det = Detector(model, args.img, ["unripe", "ripe"], device=device)
        params = sum(p.numel() for p in model.parameters()) / 1e6
        unfolded = Detector(model, args.img, ["unripe", "ripe"], device=device)
        unfolded.model = copy.deepcopy(model).eval().to(device, memory_format=det.memory_format)
        oracle, oracle_bn = _paired_median_ms([lambda: det.max_confidence([frame]),
                                               lambda: unfolded.max_confidence([frame])], args.repeats)
        detect = _median_ms(lambda: det.detect([frame]), args.repeats)
        batch = _median_ms(lambda: det.max_confidence(frames), max(3, args.repeats // 4), warmup=1)
        if half is not None:
            det_h = Detector(model, args.img, ["unripe", "ripe"], device=device, precision="auto")
            oracle_h = _median_ms(lambda: det_h.max_confidence([frame]), args.repeats)
            batch_h = _median_ms(lambda: det_h.max_confidence(frames), max(3, args.repeats // 4), warmup=1)
        # training step
        train_model = YOLO(name, 2, width=width, head=kind, box_bins=bins).to(device, memory_format=torch.channels_last).train()
        opt = torch.optim.AdamW(train_model.parameters(), 1e-3)
        loss_cfg = LossConfig(box_loss="ciou", positive_iou=0.35) if args.loss == "berry" else \
            LossConfig(box_loss="ciou" if bins else "mse")
        x = torch.rand(16, 3, args.img, args.img, device=device)
        xy = torch.rand(96, 2) * (args.img - 40)
        t = Targets(torch.cat([xy, xy + 20 + torch.rand(96, 2) * 20], 1), torch.randint(0, 2, (96,)),
                    torch.arange(16).repeat_interleave(6), torch.zeros(96, dtype=torch.bool)).to(device)

        def step(half=None):
            with torch.autocast(device.type, dtype=half, enabled=half is not None):
                raw = train_model(x.contiguous(memory_format=torch.channels_last))
            loss, _ = region_loss(raw.float(), t, train_model.anchors, cfg=loss_cfg, stride=train_model.stride,
                                  box_bins=bins)
            opt.zero_grad()
            loss.backward()
            opt.step()

        train_ms = _median_ms(step, max(3, args.repeats // 5), warmup=1)
        row = [f"{name} x{width}" + (f" {kind}" if kind != "coupled" else "") + (f" box-bins {bins}" if bins else ""), f"{params:.2f}", f"{oracle:.1f}",
               f"{oracle_bn:.1f}", f"{oracle_bn / oracle:.2f}", f"{detect:.1f}", f"{16000 / batch:.1f}", f"{16000 / train_ms:.1f}"]
        if half is not None:
            row.append(f"{16000 / _median_ms(lambda: step(half), max(3, args.repeats // 5), warmup=1):.1f}")
            row += [f"{oracle_h:.1f}", f"{16000 / batch_h:.1f}"]
        if with_onnx:
            o_ms, o_fps = _onnx_figures(YOLO(name, 2, width=width, head=kind, box_bins=bins), args.img, frame, frames,
                                        args.repeats)
            row += [f"{o_ms:.1f}", f"{oracle / o_ms:.2f}", f"{o_fps:.1f}", f"{o_fps * batch / 16000:.2f}"]
        rows.append(row)
    print(f"berrydet benchmark: {args.img} px, device {device}, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads; medians of {args.repeats} calls; training loss {args.loss}'s")
    head = ["model", "params (M)", "oracle ms/frame", "oracle ms/frame, BatchNorm unfolded", "unfolded / folded time",
            "detect+NMS ms/frame", "batch-16 frames/s", "train img/s"]
    if half is not None:
        h = str(half).removeprefix("torch.")
        head += [f"train img/s, {h} autocast", f"oracle ms/frame, {h} autocast", f"batch-16 frames/s, {h} autocast"]
    if with_onnx:
        import onnxruntime

        head += [f"onnxruntime {onnxruntime.__version__} oracle ms/frame", "torch / onnxruntime time",
                 "onnxruntime batch-16 frames/s", "onnxruntime / torch frames/s"]
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print("target: oracle <= 33 ms a 416 px frame (>= 30 FPS, the paper's figure on a Tesla K80)")


if __name__ == "__main__":
    main()
