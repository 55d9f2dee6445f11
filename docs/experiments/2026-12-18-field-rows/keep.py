"""Copies a berrydet run's small files into this folder: args.json, results.csv, and each evaluation's
metrics.json without its PR arrays (precision and recall at confidence 0.6 for each IoU kept as
`at_confidence_0.6`), its unmatched-detection sheet and list.

    python docs/experiments/2026-12-18-field-rows/keep.py RUN NAME [EVAL_DIR=LABEL ...] [--into FOLDER]

(into this script's folder, or FOLDER: another record's).
"""
import json
import shutil
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def trimmed(metrics: dict) -> dict:
    m = dict(metrics)
    pc = m.pop("pr_curve", None)
    if pc:
        conf = np.asarray(pc["confidences"])
        k = int(np.argmin(np.abs(conf - 0.6)))
        m["at_confidence_0.6"] = {f"{iou:.1f}": {"precision": round(float(p[k]), 4), "recall": round(float(r[k]), 4)}
                                  for iou, p, r in zip(pc["ious"], pc["precision"], pc["recall"])}
        m["num_gt"] = pc["num_gt"]
    return m


def main():
    args = sys.argv[1:]
    root = HERE
    if "--into" in args:
        k = args.index("--into")
        root, args = Path(args[k + 1]), args[:k] + args[k + 2:]
    run, name, evals = Path(args[0]), args[1], args[2:]
    out = root / name
    out.mkdir(exist_ok=True)
    for f in ("args.json", "results.csv"):
        if (run / f).exists():
            shutil.copy(run / f, out / f)
    for spec in evals:
        d, label = spec.split("=")
        d = run / d
        (out / f"metrics-{label}.json").write_text(json.dumps(trimmed(json.loads((d / "metrics.json").read_text())), indent=1))
        for f, g in (("unmatched.png", f"unmatched-{label}.jpg"), ("unmatched.json", f"unmatched-{label}.json")):
            if (d / f).exists():
                if f.endswith(".png"):
                    import cv2

                    cv2.imwrite(str(out / g), cv2.imread(str(d / f)), [cv2.IMWRITE_JPEG_QUALITY, 80])
                else:
                    shutil.copy(d / f, out / g)
    print(f"kept {run} in {out}")


if __name__ == "__main__":
    main()
