"""Candidate unlabelled red berries on the field photos' test split: the ripe detections (confidence >= --conf)
of each detector given, at its input size (and TTA where named), that meet no label at IoU >= 0.3, grouped
across detectors (IoU >= 0.5 to a group's first, highest-scoring, box: the group's box). Writes
candidates.json and, for judging by eye, one drawing per photo (labels green, candidates red and numbered).

    python candidates.py DATASET OUT --detector NAME=CKPT:SIZE[:tta] ... [--conf 0.1]
"""
import argparse
import json
from pathlib import Path

import cv2
import numpy as np
import torch
from torchvision.ops import box_iou

from berrydet import Detector

ap = argparse.ArgumentParser()
ap.add_argument("dataset")
ap.add_argument("out")
ap.add_argument("--detector", action="append", required=True)
ap.add_argument("--conf", type=float, default=0.1)
ap.add_argument("--split", default="test")
a = ap.parse_args()
torch.set_num_threads(2)

root, out = Path(a.dataset), Path(a.out)
(out / "drawings").mkdir(parents=True, exist_ok=True)
coco = json.loads((root / "annotations" / f"instances_{a.split}.json").read_text())
ripe = next(c["id"] for c in coco["categories"] if c["name"] == "ripe")
labels = {im["id"]: [] for im in coco["images"]}
for an in coco["annotations"]:
    if an["category_id"] == ripe:
        x, y, w, h = an["bbox"]
        labels[an["image_id"]].append([x, y, x + w, y + h])

dets = {}
for spec in a.detector:
    name, rest = spec.split("=", 1)
    ckpt, size, *tta = rest.split(":")
    d = Detector.load(ckpt, img_size=int(size), tta=bool(tta and tta[0] == "tta"))
    dets[name] = d

groups_all = []
for im in sorted(coco["images"], key=lambda i: i["id"]):
    rgb = cv2.cvtColor(cv2.imread(str(root / "images" / a.split / im["file_name"])), cv2.COLOR_BGR2RGB)
    lab = torch.tensor(labels[im["id"]], dtype=torch.float32).reshape(-1, 4)
    cands = []  # (score, box, detector)
    for name, d in dets.items():
        got = d.detect(rgb, conf_thresh=a.conf)[0]
        keep = got.classes == d.class_names.index("ripe")
        for b, s in zip(got.boxes[keep], got.scores[keep]):
            if len(lab) and float(box_iou(b[None], lab).max()) >= 0.3:
                continue
            cands.append((float(s), [float(v) for v in b], name))
    cands.sort(key=lambda c: -c[0])
    groups = []
    for s, b, name in cands:
        for g in groups:
            if float(box_iou(torch.tensor([b]), torch.tensor([g["box"]]))[0, 0]) >= 0.5:
                g["members"].setdefault(name, s)
                break
        else:
            groups.append({"box": b, "members": {name: s}})
    draw = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    for b in labels[im["id"]]:
        cv2.rectangle(draw, (int(b[0]), int(b[1])), (int(b[2]), int(b[3])), (0, 255, 0), 1)
    for k, g in enumerate(groups):
        g["id"] = f"{im['id']}-{k}"
        g["image_id"] = im["id"]
        x0, y0, x1, y1 = (int(round(v)) for v in g["box"])
        cv2.rectangle(draw, (x0, y0), (x1, y1), (0, 0, 255), 1)
        cv2.putText(draw, str(k), (x0, max(10, y0 - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1)
        groups_all.append(g)
    cv2.imwrite(str(out / "drawings" / f"{im['id']}.jpg"), draw, [cv2.IMWRITE_JPEG_QUALITY, 92])
    print(im["id"], len(labels[im["id"]]), "labels", len(groups), "candidates", flush=True)
(out / "candidates.json").write_text(json.dumps({"conf": a.conf, "detectors": a.detector, "split": a.split,
                                                 "candidates": groups_all}, indent=1))
print(len(groups_all), "candidates on", len(coco["images"]), "photos")
