"""How the detector's boxes differ from the photos' labels: a diagnostic on one split.

    python docs/experiments/2026-12-22-field-plants/boxes.py CKPT DATA --split val [--img 416] [--out FILE]

Pairs each labelled ripe berry with a detection of confidence >= 0.6 (greedy one-to-one, the highest
IoU first, as berrydet eval's recall) at IoU >= 0.1, and prints the median ratio of the label's width and
height to the detection's, how many pairs reach IoU 0.5, and the recall at IoU 0.5 that the same
detections would have with every box scaled about its centre by a factor (a diagnostic of a size bias
between the rendered labels and the photos' labels, not a setting of the detector). Each labelled berry
that the reward point misses is counted by the best ripe detection at IoU >= 0.3 near it: one of
confidence >= 0.6 (a box of the wrong extent), 0.25-0.6, under 0.25, or none (`misses`).
"""
import argparse
import json
from pathlib import Path

import numpy as np

from berrydet.boxes import box_iou
from berrydet.data import CocoDetection, resolve_split
from berrydet.detector import Detector
from berrydet.evaluate import greedy_pairs, predict_dataset


def xyxy(b):
    return [b[0], b[1], b[0] + b[2], b[1] + b[3]]


def scaled(boxes: np.ndarray, s: float) -> np.ndarray:
    c = (boxes[:, :2] + boxes[:, 2:]) / 2
    half = (boxes[:, 2:] - boxes[:, :2]) / 2 * s
    return np.concatenate([c - half, c + half], axis=1)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ckpt")
    p.add_argument("data")
    p.add_argument("--split", default="val")
    p.add_argument("--img", type=int, default=None)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    det = Detector.load(a.ckpt, img_size=a.img)
    ann, root = resolve_split(a.data, a.split)
    ds = CocoDetection(ann, root, det.img_size)
    cid = ds.category_ids[ds.class_names.index("ripe")]
    results = predict_dataset(det, ds)
    doc = json.loads(Path(ann).read_text(encoding="utf-8"))
    gts, dets = {}, {}
    for g in doc["annotations"]:
        if g["category_id"] == cid and not g.get("iscrowd", 0):
            gts.setdefault(g["image_id"], []).append(xyxy(g["bbox"]))
    scored = {}
    for r in results:
        if r["category_id"] == cid:
            scored.setdefault(r["image_id"], []).append((r["score"], xyxy(r["bbox"])))
            if r["score"] >= 0.6:
                dets.setdefault(r["image_id"], []).append(xyxy(r["bbox"]))
    factors = [0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4]
    n_gt = sum(len(v) for v in gts.values())
    matched = {s: 0 for s in factors}
    rw, rh, ious = [], [], []
    misses = {"confidence >= 0.6, IoU 0.3-0.5": 0, "confidence 0.25-0.6": 0, "confidence < 0.25": 0, "none": 0}
    for img, g in gts.items():
        g = np.asarray(g, float)
        d = np.asarray(dets.get(img, []), float).reshape(-1, 4)
        hit = {j for _, j in greedy_pairs(box_iou(d, g), 0.5)} if len(d) else set()
        sc = scored.get(img, [])
        near = box_iou(np.asarray([b for _, b in sc], float).reshape(-1, 4), g) if sc else np.zeros((0, len(g)))
        for j in set(range(len(g))) - hit:
            best = max((s for (s, _), o in zip(sc, near[:, j]) if o >= 0.3), default=None)
            key = ("none" if best is None else "confidence >= 0.6, IoU 0.3-0.5" if best >= 0.6
                   else "confidence 0.25-0.6" if best >= 0.25 else "confidence < 0.25")
            misses[key] += 1
        if not len(d):
            continue
        for s in factors:
            matched[s] += len(greedy_pairs(box_iou(scaled(d, s), g), 0.5))
        iou = box_iou(d, g)
        for k, j in greedy_pairs(iou, 0.1):
            rw.append((g[j, 2] - g[j, 0]) / max(d[k, 2] - d[k, 0], 1e-6))
            rh.append((g[j, 3] - g[j, 1]) / max(d[k, 3] - d[k, 1], 1e-6))
            ious.append(iou[k, j])
    rw, rh, ious = map(np.asarray, (rw, rh, ious))
    out = {"ckpt": a.ckpt, "data": a.data, "split": a.split, "img_size": det.img_size, "labels": n_gt,
           "pairs_iou_0.1": len(ious), "pairs_iou_0.5": int((ious >= 0.5).sum()),
           "label_over_detection_width": {"median": float(np.median(rw)), "p25": float(np.percentile(rw, 25)),
                                          "p75": float(np.percentile(rw, 75))},
           "label_over_detection_height": {"median": float(np.median(rh)), "p25": float(np.percentile(rh, 25)),
                                           "p75": float(np.percentile(rh, 75))},
           "recall_iou_0.5_boxes_scaled": {str(s): matched[s] / n_gt for s in factors},
           "misses": misses}
    print(json.dumps(out, indent=1))
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
