"""Training: one function, one run folder (``results.csv``, ``results.png``, ``best.pt``, ``last.pt``).

Reads top to bottom: data -> anchors (k-means on the training boxes, stored in the checkpoint) ->
model -> optimiser and schedule -> epochs of region-loss steps -> validation mAP (pycocotools) ->
checkpoints. Departures from darknet's recipe are named in ``TrainConfig`` (``berrydet.config``,
re-exported here). Seeded by ``cfg.seed`` inside forked torch RNGs: the caller's random state is untouched.
"""

from __future__ import annotations

import contextlib
import csv
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from berrydata.atomic import atomic_open, atomic_write_json

from .anchors import kmeans_anchors, mean_best_iou
from .checkpoint import load_checkpoint, save_checkpoint
from .config import NUM_ANCHORS, TrainConfig
from .data import Augment, CocoDetection, collate, resolve_split
from .errors import DetError
from .evaluate import coco_metrics, predict_dataset
from .loss import Targets, region_loss
from .model import VOC_ANCHORS, YOLO
from .plots import plot_history

__all__ = ["TrainConfig", "train", "pick_device"]


def pick_device(name: str | None = None) -> torch.device:
    if name:
        try:
            return torch.device(name)
        except RuntimeError:
            raise DetError(f"unknown device {name!r}") from None
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def _lr_at(step: float, total: float, warmup: float, lr: float) -> float:
    if step < warmup:
        return lr * (step + 1) / warmup
    p = (step - warmup) / max(1.0, total - warmup)
    return lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(1.0, p))))


def _resize_batch(x: torch.Tensor, t: Targets, size: int) -> tuple[torch.Tensor, Targets]:
    s = size / x.shape[-1]
    return F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False), \
        Targets(t.boxes * s, t.classes, t.batch_index, t.crowd)


@contextlib.contextmanager
def _seeded(seed: int, device: torch.device):
    """torch's RNGs (CPU, and ``device`` if CUDA) start from ``seed`` inside; the caller's states come back after."""
    cuda = [device.index if device.index is not None else torch.cuda.current_device()] if device.type == "cuda" else []
    with torch.random.fork_rng(devices=cuda, device_type="cuda"):
        torch.default_generator.manual_seed(seed)
        for i in cuda:
            with torch.cuda.device(i):
                torch.cuda.manual_seed(seed)
        yield


def train(cfg: TrainConfig, progress: bool = True, log=print) -> dict:
    """Train a detector; returns the final history row. The run folder is ``cfg.out``.

    Seeded by ``cfg.seed`` alone; the caller's random state is left as it was (torch's RNGs are forked,
    numpy's global RNG is not used)."""
    device = pick_device(cfg.device)
    with _seeded(cfg.seed, device):
        return _train(cfg, device, progress, log)


def _train(cfg: TrainConfig, device: torch.device, progress: bool, log) -> dict:
    from tqdm import tqdm

    out = Path(cfg.out)
    # -- data
    tr_ann, tr_root = resolve_split(cfg.data, cfg.train_split)
    va_ann, va_root = resolve_split(cfg.data, cfg.val_split)
    train_ds = CocoDetection(tr_ann, tr_root, cfg.img, Augment() if cfg.augment else None, cfg.seed)
    val_ds = CocoDetection(va_ann, va_root, cfg.img)
    if len(train_ds) == 0:
        raise DetError(f"the {cfg.train_split!r} split of {cfg.data} has no images")
    # -- resume or start
    ckpt = None
    if cfg.resume:
        ckpt = load_checkpoint(out / "last.pt")
    elif (out / "last.pt").exists():
        raise DetError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
    # -- anchors: k-means with the 1 - IoU distance on the training boxes (grid cells)
    if ckpt is not None:
        anchors = np.asarray(ckpt["anchors"])
    elif cfg.anchors == "voc":
        anchors = np.asarray(VOC_ANCHORS)
    else:
        wh = train_ds.box_sizes()
        enough = len(wh) >= NUM_ANCHORS
        anchors = kmeans_anchors(wh, NUM_ANCHORS, seed=cfg.seed) if enough else np.asarray(VOC_ANCHORS)
        log(f"anchors (k-means, grid cells): {np.round(anchors, 2).tolist()}; mean best IoU "
            f"{mean_best_iou(wh, anchors * 32):.3f} (VOC anchors: {mean_best_iou(wh, np.asarray(VOC_ANCHORS) * 32):.3f})"
            if enough else f"fewer than {NUM_ANCHORS} boxes: VOC anchors")
    model = YOLO(cfg.model, len(train_ds.class_names), anchors.tolist(), cfg.width).to(device)
    if cfg.optimizer == "adamw":
        opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    else:
        opt = torch.optim.SGD(model.parameters(), lr=cfg.lr, momentum=0.9, weight_decay=cfg.weight_decay)
    history, start_epoch, best = [], 0, -1.0
    if ckpt is not None:
        model.load_state_dict(ckpt["state_dict"])
        opt.load_state_dict(ckpt["optimizer"])
        history, start_epoch, best = list(ckpt["history"]), int(ckpt["epoch"]) + 1, float(ckpt["best_map"])
        if start_epoch >= cfg.epochs:
            log(f"{out} already trained {start_epoch} epochs")
            return history[-1] if history else {}
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "args.json", asdict(cfg), indent=2)
    amp = device.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=amp)
    steps_per_epoch = math.ceil(len(train_ds) / cfg.batch)
    total = cfg.epochs * steps_per_epoch
    warm = max(1.0, cfg.warmup_epochs * steps_per_epoch)
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 7]))
    extra = dict(class_names=train_ds.class_names, category_ids=train_ds.category_ids)
    for epoch in range(start_epoch, cfg.epochs):
        train_ds.set_epoch(epoch)
        g = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)
        loader = torch.utils.data.DataLoader(train_ds, batch_size=cfg.batch, shuffle=True, generator=g,
                                             num_workers=cfg.workers, collate_fn=collate, drop_last=False,
                                             persistent_workers=False)
        model.train()
        sums, n_img, t0 = {}, 0, time.perf_counter()
        bar = tqdm(loader, desc=f"epoch {epoch + 1}/{cfg.epochs}", disable=not progress, leave=False, dynamic_ncols=True)
        for k, (x, tg, _) in enumerate(bar):
            step = epoch * steps_per_epoch + k
            for group in opt.param_groups:
                group["lr"] = _lr_at(step, total, warm, cfg.lr)
            x, tg = x.to(device, non_blocking=True), tg.to(device)
            if cfg.multiscale:
                x, tg = _resize_batch(x, tg, int(rng.integers(max(2, cfg.img // 32 - 3), cfg.img // 32 + 4)) * 32)
            with torch.autocast(device.type, enabled=amp):
                raw = model(x)
            try:
                loss, terms = region_loss(raw.float(), tg, model.anchors, seen=step * cfg.batch)
            except FloatingPointError as e:
                raise DetError(f"epoch {epoch + 1}, batch {k + 1}: {e}") from None
            opt.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.unscale_(opt)
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            scaler.step(opt)
            scaler.update()
            n_img += len(x)
            terms["loss"] = float(loss.detach())
            for key, v in terms.items():
                sums[key] = sums.get(key, 0.0) + v * len(x)
            bar.set_postfix(loss=f"{terms['loss']:.3f}", obj=f"{terms['obj']:.3f}", img_s=f"{n_img / (time.perf_counter() - t0):.1f}")
        bar.close()
        train_time = time.perf_counter() - t0
        # -- validation mAP
        m = coco_metrics(va_ann, predict_dataset(model, val_ds, device)) if len(val_ds) else {"AP": 0, "AP50": 0, "per_class": {}}
        ripe = m["per_class"].get("ripe", {}).get("AP50", 0.0)
        row = {"epoch": epoch + 1, "lr": opt.param_groups[0]["lr"],
               **{k: sums.get(k, 0.0) / max(1, n_img) for k in ("loss", "coord", "obj", "noobj", "cls")},
               "val_AP": m["AP"], "val_AP50": m["AP50"], "val_ripe_AP50": ripe,
               "train_s": round(train_time, 2), "img_s": round(n_img / train_time, 2)}
        history.append(row)
        with atomic_open(out / "results.csv", "w", newline="") as f:  # rewritten whole each epoch
            w = csv.DictWriter(f, fieldnames=list(row))
            w.writeheader()
            w.writerows(history)
        plot_history(history, out / "results.png")
        is_best = m["AP50"] > best
        best = max(best, m["AP50"])
        save_checkpoint(out / "last.pt", model, cfg.img, **extra, epoch=epoch, optimizer=opt.state_dict(),
                        best_map=best, history=history, seed=cfg.seed, args=asdict(cfg))
        if is_best:
            save_checkpoint(out / "best.pt", model, cfg.img, **extra, epoch=epoch, best_map=best, history=history,
                            seed=cfg.seed, args=asdict(cfg))
        log(f"epoch {epoch + 1}/{cfg.epochs}: loss {row['loss']:.3f}  val AP50 {m['AP50']:.3f}  AP {m['AP']:.3f}  "
            f"ripe AP50 {ripe:.3f}  {row['img_s']:.1f} img/s")
    return history[-1]
