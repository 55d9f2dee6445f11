"""Crop sheets of the candidates to judge (RULE.txt): every group of candidates.json whose highest score is
>= --min-score, in the file's order, 48 a sheet (8 x 6); a crop is the group's box (red) in a square of
twice its longer side (at least 64 px) around it, with the labels there (green), scaled to 128 px; its caption
is the sheet's index of it. Writes sheet-K.png and index.json (sheet, index -> group id).

    python sheets.py DATASET CANDIDATES OUT [--min-score 0.5]
"""
import argparse
import json
from pathlib import Path

import cv2
import numpy as np

ap = argparse.ArgumentParser()
ap.add_argument("dataset")
ap.add_argument("candidates")
ap.add_argument("out")
ap.add_argument("--min-score", type=float, default=0.5)
a = ap.parse_args()
root, out = Path(a.dataset), Path(a.out)
out.mkdir(parents=True, exist_ok=True)
c = json.loads(Path(a.candidates).read_text())
coco = json.loads((root / "annotations" / f"instances_{c['split']}.json").read_text())
files = {im["id"]: im["file_name"] for im in coco["images"]}
labels = {}
for an in coco["annotations"]:
    x, y, w, h = an["bbox"]
    labels.setdefault(an["image_id"], []).append((x, y, x + w, y + h))
todo = [g for g in c["candidates"] if max(g["members"].values()) >= a.min_score]
CELL, COLS, ROWS, CAP = 128, 8, 6, 16
index, cache = [], {}
for s in range(0, len(todo), COLS * ROWS):
    sheet = np.full((ROWS * (CELL + CAP), COLS * CELL, 3), 255, np.uint8)
    for k, g in enumerate(todo[s:s + COLS * ROWS]):
        im = g["image_id"]
        if im not in cache:
            cache = {im: cv2.imread(str(root / "images" / c["split"] / files[im]))}
        img = cache[im]
        H, W = img.shape[:2]
        x0, y0, x1, y1 = g["box"]
        side = max(64.0, 2 * max(x1 - x0, y1 - y0))
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        l, t = int(round(cx - side / 2)), int(round(cy - side / 2))
        n = int(round(side))
        pad = cv2.copyMakeBorder(img, n, n, n, n, cv2.BORDER_CONSTANT, value=(128, 128, 128))
        crop = cv2.resize(pad[t + n:t + 2 * n, l + n:l + 2 * n], (CELL, CELL), interpolation=cv2.INTER_CUBIC)
        f = CELL / n

        def rect(b, colour):
            p = (int(round((b[0] - l) * f)), int(round((b[1] - t) * f)))
            q = (int(round((b[2] - l) * f)), int(round((b[3] - t) * f)))
            cv2.rectangle(crop, p, q, colour, 1)
        for b in labels.get(im, []):
            rect(b, (0, 255, 0))
        rect(g["box"], (0, 0, 255))
        r, col = divmod(k, COLS)
        sheet[r * (CELL + CAP):r * (CELL + CAP) + CELL, col * CELL:(col + 1) * CELL] = crop
        cv2.putText(sheet, str(k), (col * CELL + 4, r * (CELL + CAP) + CELL + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1)
        index.append({"sheet": s // (COLS * ROWS), "index": k, "group": g["id"]})
    cv2.imwrite(str(out / f"sheet-{s // (COLS * ROWS)}.png"), sheet)
(out / "index.json").write_text(json.dumps(index))
print(len(todo), "groups on", (len(todo) + COLS * ROWS - 1) // (COLS * ROWS), "sheets")
