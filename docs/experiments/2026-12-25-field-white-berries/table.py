"""The record's table: the candidate (white berries) beside the default's three seeds on the recipe field, from
the kept metrics files; and the candidate against field-labels-completed's sets R and RT beside seed 2.

    python docs/experiments/2026-12-25-field-white-berries/table.py   (from the repository root)
"""
import json
from pathlib import Path

E = Path("docs/experiments")
RUNS = {"seed 0": E / "2026-12-24-field-default-config/det-field-s8",
        "seed 1": E / "2026-12-24-field-default-seeds/det-field-s8-seed1",
        "seed 2": E / "2026-12-25-field-default-seed2/det-field-s8-seed2",
        "white berries, seed 0": E / "2026-12-25-field-white-berries/det-field-white"}


def cells(m):
    at = m["at_confidence_0.6"]
    return (f"{m['AP50']:.3f} | {m['AP']:.3f} | {m['operating_point']['recall']:.3f} ({at['0.3']['recall']:.3f}) | "
            f"{m['operating_point']['precision']:.3f}")


print("| detector, recipe | split, setting | AP50 | AP | recall at 0.6 (IoU 0.3) | precision at 0.6 |")
print("|---|---|---|---|---|---|")
for split in ("val-512-tta", "test-512-tta", "test-416"):
    for name, d in RUNS.items():
        m = json.loads((d / f"metrics-field-{split}.json").read_text())
        print(f"| {name} | {split} | {cells(m)} |")
L = E / "2026-12-25-field-labels-completed"
for s in ("R", "RT"):
    seed2 = json.loads((L / f"metrics-syn-{s}.json").read_text())
    seed2["at_confidence_0.6"] = {"0.3": {"recall": float("nan")}}
    m = json.loads((RUNS["white berries, seed 0"] / f"metrics-field-test-512-tta-{s}.json").read_text())
    print(f"| seed 2 (its own boxes among the added) | test-512-tta, set {s} | {cells(seed2)} |")
    print(f"| white berries, seed 0 | test-512-tta, set {s} | {cells(m)} |")
