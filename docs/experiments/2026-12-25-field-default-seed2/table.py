"""The record's tables from the three seeds' metrics files: python table.py (from the repository root)."""
import json
import statistics
from pathlib import Path

E = Path("docs/experiments")
SEEDS = {0: E / "2026-12-24-field-default-config/det-field-s8", 1: E / "2026-12-24-field-default-seeds/det-field-s8-seed1",
         2: E / "2026-12-25-field-default-seed2/det-field-s8-seed2"}
T = 4.303  # Student's t, 2 degrees of freedom, 95 %


def figures(m):
    return [m["operating_point"]["recall"], m["at_confidence_0.6"]["0.3"]["recall"],  # at IoU 0.3
            m["AP50"], m["AP"], m["AP75"], m["operating_point"]["precision"]]


def row(vals):
    return " | ".join("" if v is None else f"{v:.3f}" for v in vals)


for split, settings in [("val", ["416", "416-tta", "512", "512-tta", "608", "608-tta"]), ("test", ["512-tta", "416"])]:
    print(f"\n## {split}")
    for s in settings:
        ms = {k: json.loads((d / f"metrics-field-{split}-{s}.json").read_text()) for k, d in SEEDS.items()}
        if split == "val":
            print(f"| {s} | " + " | ".join(f"{ms[k]['operating_point']['recall']:.3f} / {ms[k]['AP50']:.3f}" for k in SEEDS) + " |")
            continue
        cols = {k: figures(m) for k, m in ms.items()}
        for k in SEEDS:
            print(f"| {s} | {k} | {row(cols[k])} |")
        stat = []
        for i in range(len(cols[0])):
            v = [cols[k][i] for k in SEEDS]
            if None in v:
                stat.append("")
                continue
            mu, sd = statistics.mean(v), statistics.stdev(v)
            h = T * sd / len(v) ** 0.5
            stat.append(f"{mu:.3f} ± {sd:.3f} [{mu - h:.3f}, {mu + h:.3f}]")
        print(f"| {s} | mean ± sd [95 % t interval] | " + " | ".join(stat) + " |")
