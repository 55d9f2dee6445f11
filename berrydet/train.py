"""Training: one function, one run folder (``results.csv``, ``steps.csv``, ``results.png``, ``best.pt``,
``last.pt``, and TensorBoard event files when tensorboard is installed).

Reads top to bottom: data -> anchors (k-means on the training boxes, stored in the checkpoint) ->
model -> optimiser and schedule -> epochs of region-loss steps -> validation mAP (pycocotools) ->
checkpoints. Departures from darknet's recipe are named in ``TrainConfig`` (``berrydet.config``,
re-exported here). Seeded by ``cfg.seed`` inside forked torch RNGs: the caller's random state is untouched.
Under torchrun (or ``--nproc``) the same function trains data-parallel (``berrydet.distributed``):
the same batches, schedule and files as one process.
"""

from __future__ import annotations

import contextlib
import csv
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from berrydata.atomic import atomic_open, atomic_write_json

from .anchors import kmeans_anchors, mean_best_iou
from .checkpoint import bins_of, head_of, init_weights, load_checkpoint, save_checkpoint
from .config import CELLS_XY_SCALE, NUM_ANCHORS, TrainConfig, cells_of
from .data import Augment, CocoDetection, collate, resolve_split
from .device import autocast_dtype, pick_device
from .distributed import Dist, global_batchnorm
from .errors import DetError
from .evaluate import coco_metrics, predict_dataset
from .loss import LossConfig, Targets, region_loss
from .model import MODELS, VOC_ANCHORS, YOLO
from .plots import plot_history

__all__ = ["TrainConfig", "train", "pick_device"]

#: results.csv's columns of wall time, which best.pt leaves out (its bytes then depend on the training alone)
WALL_TIMES = ("train_s", "img_s")


def _lr_at(step: float, total: float, warmup: float, lr: float) -> float:
    if step < warmup:
        return lr * (step + 1) / warmup
    p = (step - warmup) / max(1.0, total - warmup)
    return lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(1.0, p))))


def mosaic_share(cfg: TrainConfig, epoch: int) -> float:
    """The share of mosaics in epoch ``epoch`` (0-based): ``cfg.mosaic``, or 0 in the last ``cfg.close_mosaic``."""
    return cfg.mosaic if epoch < cfg.epochs - cfg.close_mosaic else 0.0


def epoch_augment(cfg: TrainConfig, epoch: int) -> Augment:
    """The augmentation of epoch ``epoch`` (0-based): its share of mosaics (``mosaic_share``) and its
    rescale range, 1 -+ ``cfg.scale_jitter``, or none (1, 1) in the last ``cfg.close_scale`` epochs."""
    j = cfg.scale_jitter if epoch < cfg.epochs - cfg.close_scale else 0.0
    return Augment(mosaic=mosaic_share(cfg, epoch), scale=(1.0 - j, 1.0 + j))


def _resize_batch(x: torch.Tensor, t: Targets, size: int) -> tuple[torch.Tensor, Targets]:
    s = size / x.shape[-1]
    return F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False), \
        Targets(t.boxes * s, t.classes, t.batch_index, t.crowd)


class WeightEMA:
    """An exponential moving average of a model's state (weights and BatchNorm statistics), as YOLOv5's
    ModelEMA (departure: YOLOv2 validates the trained weights). The decay ramps up as
    min(decay, (1 + n) / (10 + n)) after n updates, so that early averages do not hold the random start."""

    def __init__(self, model: torch.nn.Module, decay: float, updates: int = 0):
        import copy

        # a data-parallel model's batch norms hold their process group, which does not copy: the average
        # (evaluated, so normalising with its running statistics) gets None in its place
        groups = {id(g): None for m in model.modules() for g in (getattr(m, "group", None),
                                                                 getattr(m, "process_group", None)) if g is not None}
        self.model = copy.deepcopy(model, memo=groups).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.decay, self.updates = float(decay), int(updates)

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        self.updates += 1
        d = min(self.decay, (1 + self.updates) / (10 + self.updates))
        src = model.state_dict()
        for k, v in self.model.state_dict().items():
            if v.dtype.is_floating_point:
                v.mul_(d).add_(src[k].detach(), alpha=1 - d)
            else:
                v.copy_(src[k])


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
    d = Dist.from_env(pick_device(cfg.device))
    try:
        with _seeded(cfg.seed, d.device):
            return _train(cfg, d, progress and d.main, log if d.main else (lambda *a, **k: None))
    finally:
        d.close()


def _tensorboard(cfg: TrainConfig, out: Path, purge_step: int):
    """A SummaryWriter in the run folder, or None (off, or tensorboard not installed and not asked for)."""
    if cfg.tensorboard is False:
        return None
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        if cfg.tensorboard:
            raise DetError("--tensorboard needs tensorboard: pip install 'berry[tensorboard]'") from None
        return None
    return SummaryWriter(str(out), purge_step=purge_step)


def _train(cfg: TrainConfig, d: Dist, progress: bool, log) -> dict:
    from tqdm import tqdm

    device = d.device
    if cfg.batch % d.world:
        raise DetError(f"--batch {cfg.batch} does not split evenly over {d.world} processes")
    out = Path(cfg.out)
    # -- data
    tr_ann, tr_root = resolve_split(cfg.data, cfg.train_split)
    va_ann, va_root = resolve_split(cfg.data, cfg.val_split)
    train_ds = CocoDetection(tr_ann, tr_root, cfg.img, epoch_augment(cfg, 0) if cfg.augment else None, cfg.seed)
    val_ds = CocoDetection(va_ann, va_root, cfg.img)
    if len(train_ds) == 0:
        raise DetError(f"the {cfg.train_split!r} split of {cfg.data} has no images")
    # -- resume or start
    ckpt = None
    if cfg.resume:
        ckpt = load_checkpoint(out / "last.pt")
        diff = cfg.differences(ckpt.get("args") or {})
        if diff:
            was = (ckpt.get("args") or {}).get("config", "yolov2 (written before the named configs)")
            raise DetError(f"{out} was trained with config {was} and other settings ("
                           + ", ".join(f"{k}: {a!r} there, {b!r} here" for k, (a, b) in diff.items())
                           + "): give its --config and flags again to resume it")
    elif (out / "last.pt").exists():
        raise DetError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
    # -- anchors: k-means with the 1 - IoU distance on the training boxes (grid cells of the model's stride)
    stride = MODELS[cfg.model].stride
    voc = np.asarray(VOC_ANCHORS) * 32 / stride  # VOC's anchors are cells of 32 px
    xy_scale = CELLS_XY_SCALE[cfg.cells]  # a neighbour's centre is up to half a cell beyond it (loss.build_targets)
    init = None
    if cfg.init and ckpt is None:  # fine-tuning: the starting weights (a resumed run has its own)
        init = load_checkpoint(cfg.init)
        if (init["model"], float(init["width"])) != (cfg.model, float(cfg.width)):
            raise DetError(f"--init {cfg.init} is {init['model']} x{init['width']:g}, this run {cfg.model} "
                           f"x{cfg.width:g}: give its --model and --width (or its --config)")
        if head_of(init) != cfg.head:
            raise DetError(f"--init {cfg.init} has a {head_of(init)} head, this run a {cfg.head} one: "
                           f"give its --head")
        if bins_of(init) != cfg.box_bins:
            raise DetError(f"--init {cfg.init} was trained with --box-bins {bins_of(init)}, this run with "
                           f"--box-bins {cfg.box_bins}: give its --box-bins")
        if cells_of(init.get("xy_scale", 1.0)) != cfg.cells:
            raise DetError(f"--init {cfg.init} was trained with --cells {cells_of(init.get('xy_scale', 1.0))}, "
                           f"this run with --cells {cfg.cells}: give its --cells")
    if ckpt is not None:
        anchors = np.asarray(ckpt["anchors"])
    elif init is not None and not cfg.refit_anchors:
        anchors = np.asarray(init["anchors"])
        log(f"anchors of {cfg.init} (grid cells of {stride} px): {np.round(anchors, 2).tolist()}")
    elif cfg.anchors == "voc":
        anchors = voc
    else:
        wh = train_ds.box_sizes()
        enough = len(wh) >= NUM_ANCHORS
        anchors = kmeans_anchors(wh, NUM_ANCHORS, seed=cfg.seed, stride=stride) if enough else voc
        log(f"anchors (k-means, grid cells of {stride} px): {np.round(anchors, 2).tolist()}; mean best IoU "
            f"{mean_best_iou(wh, anchors * stride):.3f} (VOC anchors: {mean_best_iou(wh, voc * stride):.3f})"
            if enough else f"fewer than {NUM_ANCHORS} boxes: VOC anchors")
    model = YOLO(cfg.model, len(train_ds.class_names), anchors.tolist(), cfg.width, xy_scale, cfg.head, cfg.box_bins)
    if init is not None:
        kept = init_weights(model, init, train_ds.class_names)
        log(f"weights of {cfg.init}; classes by name: " + (", ".join(kept) if kept else "none in common (a new head)"))
    # channels-last: the layout oneDNN's and cuDNN's convolutions run fastest in (the same arithmetic)
    model = global_batchnorm(model, d).to(device, memory_format=torch.channels_last)
    if cfg.optimizer == "adamw":
        opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    else:
        opt = torch.optim.SGD(model.parameters(), lr=cfg.lr, momentum=0.9, weight_decay=cfg.weight_decay)
    history, steps, start_epoch, best = [], [], 0, -1.0
    ema = None
    if ckpt is not None:
        # with an EMA, a checkpoint's state_dict is the average (what predicts) and train_state_dict the weights
        model.load_state_dict(ckpt.get("train_state_dict", ckpt["state_dict"]))
        if cfg.ema:
            ema = WeightEMA(model, cfg.ema, int(ckpt.get("ema_updates", 0)))
            ema.model.load_state_dict(ckpt["state_dict"])
        opt.load_state_dict(ckpt["optimizer"])
        history, start_epoch, best = list(ckpt["history"]), int(ckpt["epoch"]) + 1, float(ckpt["best_map"])
        steps = list(ckpt.get("steps", []))
        if start_epoch >= cfg.epochs:
            log(f"{out} already trained {start_epoch} epochs")
            return history[-1] if history else {}
    if cfg.ema and ema is None:
        ema = WeightEMA(model, cfg.ema)
    loss_cfg = LossConfig(positive_iou=cfg.positive_iou, box_loss=cfg.box_loss, obj_loss=cfg.obj_loss, cells=cfg.cells,
                          assign=cfg.assign)
    # data parallel: each rank a replica; its share of every global batch (DistributedSampler's
    # interleaving of one permutation: one process draws that permutation and takes it whole)
    net = model
    if d.active:
        net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device] if device.type == "cuda" else None)
    half = autocast_dtype(device, cfg.precision)  # None: fp32
    scaler = torch.amp.GradScaler("cuda", enabled=half == torch.float16)
    steps_per_epoch = math.ceil(len(train_ds) / cfg.batch)
    total = cfg.epochs * steps_per_epoch
    warm = max(1.0, cfg.warmup_epochs * steps_per_epoch)
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 7]))
    for _ in range(start_epoch * steps_per_epoch if cfg.multiscale else 0):  # a resumed run's sizes go on
        rng.integers(max(2, cfg.img // 32 - 3), cfg.img // 32 + 4)
    extra = dict(class_names=train_ds.class_names, category_ids=train_ds.category_ids)
    sampler = torch.utils.data.DistributedSampler(train_ds, num_replicas=d.world, rank=d.rank, shuffle=True,
                                                  seed=cfg.seed * 1000, drop_last=False)
    tb = None
    if d.main:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(out / "args.json", {**asdict(cfg), "world_size": d.world,
                                              "autocast": str(half).removeprefix("torch.") if half else "fp32"}, indent=2)
        tb = _tensorboard(cfg, out, purge_step=start_epoch * steps_per_epoch)
    for epoch in range(start_epoch, cfg.epochs):
        train_ds.set_epoch(epoch)
        if cfg.augment:
            train_ds.augment = epoch_augment(cfg, epoch)
        sampler.set_epoch(epoch)  # permutation seed: seed * 1000 + epoch
        loader = torch.utils.data.DataLoader(train_ds, batch_size=cfg.batch // d.world, sampler=sampler,
                                             num_workers=cfg.workers, collate_fn=collate, drop_last=False,
                                             persistent_workers=False)
        net.train()
        sums, n_img, t0, step_losses = {}, 0, time.perf_counter(), []
        bar = tqdm(loader, desc=f"epoch {epoch + 1}/{cfg.epochs}", disable=not progress, leave=False, dynamic_ncols=True)
        for k, (x, tg, _) in enumerate(bar):
            step = epoch * steps_per_epoch + k
            for group in opt.param_groups:
                group["lr"] = _lr_at(step, total, warm, cfg.lr)
            x, tg = x.to(device, non_blocking=True), tg.to(device)
            if cfg.multiscale:
                x, tg = _resize_batch(x, tg, int(rng.integers(max(2, cfg.img // 32 - 3), cfg.img // 32 + 4)) * 32)
            x = x.contiguous(memory_format=torch.channels_last)
            with torch.autocast(device.type, dtype=half, enabled=half is not None):
                raw = net(x)
            try:
                loss, terms = region_loss(raw.float(), tg, model.anchors, seen=step * cfg.batch, cfg=loss_cfg,
                                          stride=model.stride, xy_scale=model.xy_scale, box_bins=model.box_bins)
            except FloatingPointError as e:
                raise DetError(f"epoch {epoch + 1}, batch {k + 1}: {e}") from None
            opt.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.unscale_(opt)
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            scaler.step(opt)
            scaler.update()
            if ema is not None:
                ema.update(model)
            n_img += len(x)
            terms["loss"] = float(loss.detach())
            step_losses.append((step, opt.param_groups[0]["lr"], terms["loss"] * len(x), len(x)))
            for key, v in terms.items():
                sums[key] = sums.get(key, 0.0) + v * len(x)
            bar.set_postfix(loss=f"{terms['loss']:.3f}", obj=f"{terms['obj']:.3f}", img_s=f"{n_img / (time.perf_counter() - t0):.1f}")
        bar.close()
        train_time = time.perf_counter() - t0
        # -- the epoch's figures over every rank: loss terms and images, and each step's global loss
        names = ("loss", "coord", "obj", "noobj", "cls")
        tot = d.sum_(torch.tensor([sums.get(k, 0.0) for k in names] + [n_img], dtype=torch.float64))
        per_step = d.sum_(torch.tensor([[s_[2], s_[3]] for s_ in step_losses], dtype=torch.float64).reshape(-1, 2))
        n_img = int(tot[-1])
        steps += [{"step": s_[0] + 1, "epoch": epoch + 1, "lr": s_[1], "loss": float(v[0] / v[1]), "images": int(v[1])}
                  for s_, v in zip(step_losses, per_step)]
        if not d.main:  # validation, logs and checkpoints are rank 0's; the others wait for them
            d.barrier()
            continue
        # -- validation mAP (of the average, with an EMA: what the checkpoints keep)
        final = ema.model if ema is not None else model
        m = coco_metrics(va_ann, predict_dataset(final, val_ds, device)) if len(val_ds) else {"AP": 0, "AP50": 0, "per_class": {}}
        ripe = m["per_class"].get("ripe", {}).get("AP50", 0.0)
        row = {"epoch": epoch + 1, "lr": opt.param_groups[0]["lr"],
               **{k: float(tot[i]) / max(1, n_img) for i, k in enumerate(names)},
               "val_AP": m["AP"], "val_AP50": m["AP50"], "val_ripe_AP50": ripe,
               "train_s": round(train_time, 2), "img_s": round(n_img / train_time, 2)}
        history.append(row)
        _write_csv(out / "results.csv", history)  # rewritten whole each epoch
        _write_csv(out / "steps.csv", steps)
        plot_history(history, out / "results.png")
        if tb is not None:
            for s_ in steps[-len(step_losses):]:
                tb.add_scalar("train/step_loss", s_["loss"], s_["step"])
            for k, v in row.items():
                if k != "epoch":
                    tb.add_scalar(("val/" if k.startswith("val_") else "train/") + k.removeprefix("val_"), v,
                                  (epoch + 1) * steps_per_epoch)
            tb.flush()
        is_best = m["AP50"] > best
        best = max(best, m["AP50"])
        resume_state = {} if ema is None else {
            "train_state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()}, "ema_updates": ema.updates}
        save_checkpoint(out / "last.pt", final, cfg.img, **extra, epoch=epoch, optimizer=opt.state_dict(),
                        best_map=best, history=history, steps=steps, seed=cfg.seed, args=asdict(cfg), **resume_state)
        # best.pt: the same training writes the same bytes, in one go or cut and resumed (its SHA-256 names the
        # oracle): no wall times, args with resume false, and the history's keys interned (rows loaded from
        # last.pt have keys of their own, which the pickle would share otherwise than the code's literals)
        if is_best:
            save_checkpoint(out / "best.pt", final, cfg.img, **extra, epoch=epoch, best_map=best,
                            history=[{sys.intern(k): v for k, v in r.items() if k not in WALL_TIMES} for r in history],
                            seed=cfg.seed, args={**asdict(cfg), "resume": False})
        log(f"epoch {epoch + 1}/{cfg.epochs}: loss {row['loss']:.3f}  val AP50 {m['AP50']:.3f}  AP {m['AP']:.3f}  "
            f"ripe AP50 {ripe:.3f}  {row['img_s']:.1f} img/s")
        d.barrier()
    if tb is not None:
        tb.close()
    return history[-1] if history else {}


def _write_csv(path: Path, rows: list[dict]) -> None:
    with atomic_open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else [])
        w.writeheader()
        w.writerows(rows)
