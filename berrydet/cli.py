"""The ``berrydet`` command line: thin over the library; user errors are one line and exit status 2.

Option defaults and choices come from ``berrydet.config`` (torch-free), one default per setting.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from berrydata.atomic import atomic_open, atomic_write_bytes, atomic_write_json
from berrydata.errors import OneLineGroup, one_line_errors

from . import __version__
from berrydata.options import default_of, options_from

from .config import CONFIGS, DEFAULT_CONFIG, NUM_ANCHORS, PRECISIONS, TrainConfig
from .errors import DetError


def _train_default(name: str):
    return default_of(TrainConfig, name)


def _config_defaults() -> dict:
    """Each field that a named config sets, as --help shows its default: every config's value."""
    names = {k for c in CONFIGS.values() for k in c}
    return {n: "the config's: " + ", ".join(f"{c} {v.get(n, default_of(TrainConfig, n))}" for c, v in CONFIGS.items())
            for n in names}


@click.group(cls=OneLineGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="berrydet")
def main():
    """A YOLOv2-style ripe/unripe strawberry detector: train, evaluate, predict.

    DATA is a berrydata dataset folder (or any COCO dataset laid out as DIR/annotations/instances_SPLIT.json
    and DIR/images/SPLIT).
    """


@main.command()
@click.argument("data", type=click.Path(exists=True))
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Run folder.")
@options_from(TrainConfig, shown=_config_defaults())
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last.pt (the same config and flags).")
@click.option("--nproc", default=1, show_default=True, type=click.IntRange(min=1),
              help="Data-parallel processes on this machine (one per GPU, or CPU processes over gloo); --batch is "
                   "the global batch. Several machines: torchrun -m berrydet train (docs/detector.md).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@one_line_errors
def train(data, out, resume, nproc, quiet, **given):
    """Train on DATA's train split, validating on val each epoch.

    Without flags it trains the best configuration measured (--config berry: yolov2-tiny-s8 x0.5 with a
    decoupled head, CIoU, several positive anchors and a moving average of the weights, 12 epochs, bf16
    where the CPU has it); --config berry-s8 and berry-s16 are the defaults before it, --config yolov2 the
    paper's YOLOv2 settings. Flags override single fields. The run folder gets results.csv (per
    epoch), steps.csv (per step), results.png (loss and mAP curves), best.pt, last.pt and args.json (the
    config's name and every resolved field), and TensorBoard event files when tensorboard is installed.
    Under torchrun (torchrun --nproc_per_node N -m berrydet train ...) it trains data-parallel, as --nproc N.
    """
    import os

    from .launch import launch
    from .train import train as run

    cfg = TrainConfig.named(given.pop("config") or DEFAULT_CONFIG, data=data, out=out, resume=resume, **given)
    if nproc > 1:
        if int(os.environ.get("WORLD_SIZE", "1")) > 1:
            raise DetError("--nproc launches processes itself: leave it out under torchrun")
        row = launch(cfg, nproc, progress=not quiet)
    else:
        rank = int(os.environ.get("RANK", "0"))
        try:
            row = run(cfg, progress=not quiet, log=click.echo)
        except DetError as e:
            if int(os.environ.get("WORLD_SIZE", "1")) > 1:
                raise DetError(f"rank {rank}: {e}") from None
            raise
        if rank:
            return
    click.echo(f"wrote {out}: best.pt, last.pt, results.csv, results.png (last epoch val AP50 {row.get('val_AP50', 0):.3f})")


@main.command()
@click.argument("data", type=click.Path(exists=True))
@click.option("--split", default=_train_default("train_split"), show_default=True)
@click.option("--img", default=_train_default("img"), show_default=True, type=int,
              help="Input size the anchors are for.")
@click.option("-k", "k", default=NUM_ANCHORS, show_default=True, type=click.IntRange(min=1), help="Number of anchors.")
@click.option("--seed", default=_train_default("seed"), show_default=True, type=int)
@one_line_errors
def anchors(data, split, img, k, seed):
    """Anchors by k-means (1 - IoU distance) on DATA's boxes, in grid cells of stride 32.

    With the defaults, the anchors ``berrydet train`` fits (its --img and --seed)."""
    from .anchors import kmeans_anchors, mean_best_iou
    from .data import CocoDetection, resolve_split
    from .model import VOC_ANCHORS

    import numpy as np

    ds = CocoDetection(*resolve_split(data, split), img_size=img)
    wh = ds.box_sizes()
    if len(wh) < k:
        raise DetError(f"{len(wh)} boxes are too few for {k} anchors")
    a = kmeans_anchors(wh, k, seed=seed)
    click.echo("anchors (grid cells): " + ", ".join(f"{w:.3f},{h:.3f}" for w, h in a))
    click.echo(f"mean best IoU {mean_best_iou(wh, a * 32):.3f} over {len(wh)} boxes "
               f"(VOC anchors: {mean_best_iou(wh, np.asarray(VOC_ANCHORS) * 32):.3f})")


# the options of the commands that run a checkpoint on images (eval, predict)
_img_option = click.option("--img", default=None, type=click.IntRange(min=32),
                           help="Run the detector at this input side, a multiple of its stride [default: its "
                                "training size].")
_tta_option = click.option("--tta", is_flag=True, help="Test-time augmentation: each image also run mirrored "
                           "left-right, the two views' detections merged by NMS (twice the time).")


@main.command("eval")
@click.argument("ckpt", type=click.Path())
@click.argument("data", type=click.Path(exists=True))
@click.option("--split", default="test", show_default=True)
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Folder for metrics and curves.")
@click.option("--category", default="ripe", show_default=True, help="Class of the PR curves.")
@click.option("--device", default=None)
@_img_option
@click.option("--precision", default="fp32", show_default=True, type=click.Choice(PRECISIONS),
              help="The network's arithmetic (autocast; the decode in fp32): bf16 on a CPU with native bf16, fp16 "
                   "on CUDA, auto as training's.")
@click.option("--unmatched", default=0, show_default=True, type=click.IntRange(min=0),
              help="Also draw the N highest-scoring detections at the reward point (confidence 0.6) that no "
                   "labelled box takes (IoU 0.5) on unmatched.png, listed in unmatched.json: on a partially "
                   "labelled set, are they unlabelled objects?")
@_tta_option
@one_line_errors
def evaluate(ckpt, data, split, out, category, device, img, precision, unmatched, tta):
    """COCO AP (AP, AP50, AP75, per class) and the paper's precision-recall curves on DATA's SPLIT.

    On a dataset imported with --partial-labels the headline is the recall of the labelled objects at
    the reward point; precision and AP are then lower bounds.

    Writes metrics.json, pr_curve.csv and pr_curve.png (one curve per IoU 0.1 ... 0.9, confidence 0.01 ... 1.0).
    """
    from .data import CocoDetection, resolve_split
    from .detector import Detector
    from .evaluate import coco_metrics, pr_curves, predict_dataset
    from .plots import plot_pr

    det = Detector.load(ckpt, device, img_size=img, precision=precision, tta=tta)
    ann, root = resolve_split(data, split)
    ds = CocoDetection(ann, root, det.img_size)
    if category not in ds.class_names:
        raise DetError(f"unknown category {category!r} (known: {', '.join(ds.class_names)})")
    results = predict_dataset(det, ds)
    metrics = coco_metrics(ann, results)
    doc = json.loads(Path(ann).read_text(encoding="utf-8"))
    pr = pr_curves(doc, results, ds.category_ids[ds.class_names.index(category)])
    i5 = pr["ious"].index(0.5)
    j6 = pr["confidences"].index(0.6)
    metrics.update({"split": split, "images": len(ds), "category": category, "img_size": det.img_size,
                    "precision": det.precision, "tta": det.tta,
                    "operating_point": {"confidence": 0.6, "iou": 0.5, "precision": pr["precision"][i5][j6],
                                        "recall": pr["recall"][i5][j6]},
                    "pr_curve": pr, "partial_labels": _partially_labelled(data)})
    if metrics["partial_labels"]:
        metrics["headline"] = {"recall": metrics["operating_point"]["recall"],
                               "precision_lower_bound": metrics["operating_point"]["precision"],
                               "note": "partially labelled: precision and AP are lower bounds"}
    miss = []
    if unmatched:
        from .evaluate import unmatched_detections

        miss = unmatched_detections(doc, results, ds.category_ids[ds.class_names.index(category)], conf=0.6, iou=0.5)
        metrics["unmatched_at_reward_point"] = len(miss)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "metrics.json", metrics, indent=2)
    with atomic_open(out / "pr_curve.csv", "w") as f:
        f.write("iou,confidence,precision,recall\n")
        for i, t in enumerate(pr["ious"]):
            for j, c in enumerate(pr["confidences"]):
                f.write(f"{t},{c},{pr['precision'][i][j]:.6f},{pr['recall'][i][j]:.6f}\n")
    plot_pr(pr, out / "pr_curve.png", title=f"{category}, {split} split ({len(ds)} images)")
    if unmatched:
        from .plots import detection_sheet

        atomic_write_json(out / "unmatched.json", miss[:unmatched], indent=1)
        detection_sheet(miss[:unmatched], doc, root, out / "unmatched.png")
    op = metrics["operating_point"]
    if metrics.get("partial_labels"):
        click.echo(f"partially labelled: {category} recall of the labelled objects {op['recall']:.3f} at confidence "
                   f"0.6, IoU 0.5; precision {op['precision']:.3f} and AP are lower bounds (an unlabelled object "
                   "found counts as a false detection)")
    click.echo(f"AP {metrics['AP']:.3f}  AP50 {metrics['AP50']:.3f}  AP75 {metrics['AP75']:.3f}  "
               f"{category}: AP50 {metrics['per_class'].get(category, {}).get('AP50', 0):.3f}, "
               f"precision {op['precision']:.3f} / recall {op['recall']:.3f} at confidence 0.6, IoU 0.5")
    sizes = metrics.get("per_class", {}).get(category, {}).get("by_size", {})
    if sizes:
        click.echo(f"{category} AP50 by size (sqrt(area) px): " + ", ".join(
            f"{b} {v['AP50']:.3f} ({v['boxes']} boxes)" for b, v in sizes.items()))
    click.echo(f"wrote {out}: metrics.json, pr_curve.csv, pr_curve.png"
               + (f", unmatched.json and unmatched.png ({metrics['unmatched_at_reward_point']} unmatched at the "
                  "reward point)" if unmatched else ""))


def _partially_labelled(data) -> bool:
    """Whether DATA is a berrydata dataset marked partially labelled (``berrydata import --partial-labels``)."""
    from berrydata.coco import read_manifest

    from berrydata.errors import DatasetError

    try:
        m = read_manifest(data) if Path(data).is_dir() else None
    except DatasetError:  # a foreign COCO folder's own manifest: fully labelled, as COCO assumes
        return False
    return bool(m and m.get("partial_labels"))


@main.command()
@click.argument("ckpt", type=click.Path())
@click.option("--format", "fmt", default="onnx", show_default=True, type=click.Choice(["onnx"]))
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="The exported file (e.g. best.onnx).")
@click.option("--img", default=None, type=click.IntRange(min=32),
              help="Input side of the graph, a multiple of 32 (default: the checkpoint's training size).")
@click.option("--dynamic-batch", is_flag=True, help="Any batch size (default: batch 1).")
@click.option("--opset", default=17, show_default=True, type=click.IntRange(min=13), help="ONNX opset.")
@one_line_errors
def export(ckpt, fmt, out, img, dynamic_batch, opset):
    """Export CKPT for onnxruntime: letterboxed images in, the head and its decoded boxes and confidences
    out (NMS stays outside the graph). Detector.load, berrydet eval and berryrl --detector take the file.

    Needs the onnx extra: pip install 'berry[onnx]'."""
    from .export import export_onnx

    meta = export_onnx(ckpt, out, img_size=img, dynamic_batch=dynamic_batch, opset=opset)
    click.echo(f"wrote {out}: {meta['model']} x{meta['width']}, {meta['img_size']} px, classes "
               f"{', '.join(meta['class_names'])}, batch {'dynamic' if dynamic_batch else 1}")


@main.command()
@click.argument("ckpt", type=click.Path())
@click.argument("images", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False))
@click.option("--conf", default=0.25, show_default=True, type=click.FloatRange(0, 1), help="Minimum confidence.")
@click.option("--device", default=None)
@_img_option
@_tta_option
@one_line_errors
def predict(ckpt, images, out, conf, device, img, tta):
    """Detect in IMAGES: annotated copies and detections.json (COCO results, image_id = position,
    category_id = the checkpoint's COCO category id of the class)."""
    import cv2

    from .detector import Detector

    det = Detector.load(ckpt, device, img_size=img, tta=tta)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    colours = {"ripe": (40, 40, 255), "unripe": (40, 230, 255)}
    for k, path in enumerate(images):
        bgr = cv2.imread(path, cv2.IMREAD_COLOR)
        if bgr is None:
            raise DetError(f"cannot read image {path}")
        (d,) = det.detect([cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)], conf_thresh=conf)
        for b, s, c in zip(d.boxes.numpy(), d.scores.numpy(), d.classes.numpy()):
            name = det.class_names[int(c)]
            results.append({"image_id": k, "file_name": Path(path).name, "category": name,
                            "category_id": det.category_ids[int(c)],
                            "bbox": [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])],
                            "score": float(s)})
            p0, p1 = (int(b[0]), int(b[1])), (int(b[2]), int(b[3]))
            cv2.rectangle(bgr, p0, p1, colours.get(name, (255, 255, 255)), 1)
            cv2.putText(bgr, f"{name} {s:.2f}", (p0[0], max(8, p0[1] - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                        colours.get(name, (255, 255, 255)), 1, cv2.LINE_AA)
        ok, png = cv2.imencode(".png", bgr)
        if not ok:
            raise DetError(f"cannot encode the annotated copy of {path}")
        atomic_write_bytes(out / (Path(path).stem + "_pred.png"), png.tobytes())
    atomic_write_json(out / "detections.json", results, indent=1)
    click.echo(f"wrote {out}: {len(images)} annotated images, {len(results)} detections in detections.json")


if __name__ == "__main__":  # pragma: no cover
    main()
