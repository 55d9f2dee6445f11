"""Evaluation: detections of a dataset, COCO AP with pycocotools, and the paper's precision-recall curves.

The paper's curve (its Figure "precision-recall curve"): for one class, for each IoU criterion
0.1 ... 0.9, sweep the minimum confidence from 0.01 to 1.0; at each, match detections greedily one to
one by IoU within the class (highest IoU first), and pool precision and recall over the split.
Ignore regions (``iscrowd``) neither count as ground truth nor penalise a detection inside them.
Overlaps come from ``berrydet.boxes`` (IoU; intersection over the detection's area for ignore regions).
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import torch

from .boxes import box_ioa, box_iou

__all__ = ["predict_dataset", "coco_metrics", "pr_curves", "greedy_matches", "greedy_pairs", "unmatched_detections",
           "PR_IOUS", "PR_CONFIDENCES"]

PR_IOUS = tuple(round(0.1 * k, 1) for k in range(1, 10))
PR_CONFIDENCES = tuple(np.round(np.arange(0.01, 1.0001, 0.01), 2).tolist())


@torch.no_grad()
def predict_dataset(model, dataset, device="cpu", batch_size: int = 8, conf_thresh: float = 0.005,
                    nms_iou: float = 0.4, max_det: int = 100) -> list[dict]:
    """COCO results (image_id, category_id, bbox xywh in original pixels, score) for every image.

    ``model`` is a ``YOLO`` (run on ``device``) or a ``berrydet.Detector`` (a checkpoint's or an ONNX
    export's, on its own device). ``category_id`` is the dataset's id of the class; torch's global RNG
    is not drawn from."""
    from .data import collate, unletterbox
    from .detector import Detector
    from .model import postprocess_scores, scores

    if isinstance(model, Detector):
        forward, device = model.forward, model.device
    else:
        model.eval()
        forward = lambda x: scores(model(x), model.anchors, model.stride, model.xy_scale, model.box_bins)  # noqa: E731
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False, collate_fn=collate,
                                         generator=torch.Generator())  # its own: the global RNG is left alone
    out = []
    for x, _, metas in loader:
        dets = postprocess_scores(*forward(x.to(device)), conf_thresh, nms_iou, max_det)
        for d, meta in zip(dets, metas):
            b = unletterbox(d.boxes.cpu(), meta["scale"], meta["pad"]).numpy()
            for box, score, c in zip(b, d.scores.cpu().numpy(), d.classes.cpu().numpy()):
                out.append({"image_id": meta["image_id"], "category_id": dataset.category_ids[int(c)],
                            "bbox": [float(box[0]), float(box[1]), float(box[2] - box[0]), float(box[3] - box[1])],
                            "score": float(score)})
    return out


#: The dataset's own size bins, on sqrt(area) in image pixels, ``area`` being COCO's field (berrydata:
#: the berry's visible pixels), as COCOeval bins it. COCO's bins (32 and 96 px) put almost every
#: berry in "small": in the paper recipe's 416 px test images, sqrt(area) of unripe berries is
#: 4-23 px (10th-90th percentile; 38 / 37 / 25 % in these bins), of ripe ones 10-33 px (3 / 32 / 65 %).
SIZE_BINS = (("small", 0.0, 8.0), ("medium", 8.0, 16.0), ("large", 16.0, 1e5))


def _mean_valid(p: np.ndarray) -> float:
    return float(p[p > -1].mean()) if (p > -1).any() else 0.0


def coco_metrics(ann_file, results: list[dict]) -> dict:
    """COCOeval bbox: AP, AP50, AP75 overall and AP, AP50 per category (0.0 when there is nothing),
    and the same by box size (``SIZE_BINS``): ``by_size`` overall and in each category, with the
    number of boxes of each bin."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(ann_file))
        if not results or not gt.getAnnIds(iscrowd=False):
            return {"AP": 0.0, "AP50": 0.0, "AP75": 0.0, "per_class": {}, "by_size": {}}
        dt = gt.loadRes(results)
        ev = COCOeval(gt, dt, "bbox")
        ev.params.areaRng = [[0.0, 1e10]] + [[lo * lo, hi * hi] for _, lo, hi in SIZE_BINS]
        ev.params.areaRngLbl = ["all"] + [name for name, _, _ in SIZE_BINS]
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    prec = ev.eval["precision"]  # (T, R, K, A, M): IoU 0.5:0.95, recall, category, area range, max dets

    def ap(k, a):
        return {"AP": _mean_valid(prec[:, :, k, a, -1]), "AP50": _mean_valid(prec[0, :, k, a, -1])}

    def boxes(cid, lo, hi):
        ids = gt.getAnnIds(catIds=[cid] if cid is not None else [], iscrowd=False)
        return sum(lo * lo <= gt.anns[i]["area"] < hi * hi for i in ids)

    per, by_size = {}, {}
    every = slice(None)
    for k, cid in enumerate(ev.params.catIds):
        name = gt.cats[cid]["name"]
        per[name] = {**ap(k, 0), "by_size": {b: {**ap(k, a + 1), "boxes": int(boxes(cid, lo, hi))}
                                             for a, (b, lo, hi) in enumerate(SIZE_BINS)}}
    for a, (b, lo, hi) in enumerate(SIZE_BINS):
        by_size[b] = {**ap(every, a + 1), "boxes": int(boxes(None, lo, hi)), "side_px": [lo, hi if hi < 1e5 else None]}
    return {"AP": float(ev.stats[0]), "AP50": float(ev.stats[1]), "AP75": float(ev.stats[2]), "per_class": per,
            "by_size": by_size}


def greedy_pairs(ious: np.ndarray, thresh: float) -> list[tuple[int, int]]:
    """The one-to-one (detection, ground truth) matches with IoU >= thresh, the highest IoU pairs first."""
    pairs = np.argwhere(ious >= thresh)
    if not len(pairs):
        return []
    order = np.argsort(-ious[pairs[:, 0], pairs[:, 1]], kind="stable")
    used_d, used_g, out = set(), set(), []
    for d, g in pairs[order]:
        if d not in used_d and g not in used_g:
            used_d.add(d)
            used_g.add(g)
            out.append((int(d), int(g)))
    return out


def greedy_matches(ious: np.ndarray, thresh: float) -> int:
    """Number of one-to-one matches with IoU >= thresh, taking the highest IoU pairs first."""
    return len(greedy_pairs(ious, thresh))


def unmatched_detections(gt_doc: dict, results: list[dict], category_id: int, conf: float = 0.6,
                         iou: float = 0.5) -> list[dict]:
    """The detections of ``category_id`` with score >= ``conf`` that no labelled box of the class takes
    (greedy one-to-one matching at ``iou``, as ``pr_curves``), highest score first: on a partially
    labelled set, the unlabelled objects a detector finds are among them."""
    xyxy = lambda b: [b[0], b[1], b[0] + b[2], b[1] + b[3]]  # noqa: E731
    gts = {}
    for a in gt_doc["annotations"]:
        if a["category_id"] == category_id and not a.get("iscrowd", 0):
            gts.setdefault(a["image_id"], []).append(xyxy(a["bbox"]))
    dets = {}
    for r in results:
        if r["category_id"] == category_id and r["score"] >= conf:
            dets.setdefault(r["image_id"], []).append(r)
    out = []
    for img, ds in dets.items():
        g = np.asarray(gts.get(img, []), float).reshape(-1, 4)
        d = np.asarray([xyxy(r["bbox"]) for r in ds], float).reshape(-1, 4)
        taken = {k for k, _ in greedy_pairs(box_iou(d, g), iou)} if len(g) else set()
        out += [r for k, r in enumerate(ds) if k not in taken]
    return sorted(out, key=lambda r: -r["score"])


def pr_curves(gt_doc: dict, results: list[dict], category_id: int, ious=PR_IOUS, confidences=PR_CONFIDENCES) -> dict:
    """Pooled precision and recall (len(ious), len(confidences)) for one category, as the paper.

    Detections whose box lies mostly (>= 50 % of its area) inside an ignore region of its class are
    left out, unless they also overlap a real box of the class by at least the lowest IoU criterion;
    precision is 1.0 where nothing is detected.
    """
    xyxy = lambda b: [b[0], b[1], b[0] + b[2], b[1] + b[3]]  # noqa: E731
    gts, crowds, dets = {}, {}, {}
    for a in gt_doc["annotations"]:
        if a["category_id"] != category_id:
            continue
        (crowds if a.get("iscrowd", 0) else gts).setdefault(a["image_id"], []).append(xyxy(a["bbox"]))
    for r in results:
        if r["category_id"] == category_id:
            dets.setdefault(r["image_id"], []).append(xyxy(r["bbox"]) + [r["score"]])
    n_gt = sum(len(v) for v in gts.values())
    P = np.ones((len(ious), len(confidences)))
    R = np.zeros((len(ious), len(confidences)))
    tp = np.zeros((len(ious), len(confidences)))
    nd = np.zeros(len(confidences))
    for img in {i["id"] for i in gt_doc["images"]}:
        g = np.asarray(gts.get(img, []), float).reshape(-1, 4)
        d = np.asarray(dets.get(img, []), float).reshape(-1, 5)
        c = np.asarray(crowds.get(img, []), float).reshape(-1, 4)
        if len(d) and len(c):  # drop detections inside ignore regions (area of overlap / detection area)
            best_gt_iou = box_iou(d[:, :4], g).max(1) if len(g) else np.zeros(len(d))
            d = d[~((box_ioa(d[:, :4], c) >= 0.5).any(1) & (best_gt_iou < min(ious)))]
        ious_m = box_iou(d[:, :4], g)
        for j, conf in enumerate(confidences):
            keep = d[:, 4] >= conf
            nd[j] += keep.sum()
            for i, t in enumerate(ious):
                tp[i, j] += greedy_matches(ious_m[keep], t)
    for j in range(len(confidences)):
        if nd[j] > 0:
            P[:, j] = tp[:, j] / nd[j]
        R[:, j] = tp[:, j] / n_gt if n_gt else 0.0
    return {"ious": list(ious), "confidences": list(confidences), "precision": P.tolist(), "recall": R.tolist(),
            "num_gt": int(n_gt)}
