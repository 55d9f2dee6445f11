"""The table of 2026-12-17-oracle-candidates.md: three detectors as the reward oracle inside the environment,
from this record's evaluations and 2026-12-16-detector-oracle-sizes' (the stride-32 detector trained at 416 px).

    python docs/experiments/2026-12-17-oracle-candidates/table.py
"""
import json
from pathlib import Path

from berryrl.report import markdown_table

HERE = Path(__file__).resolve().parent
SIZES = HERE.parent / "2026-12-16-detector-oracle-sizes"
RUNS = [  # (label, detector metrics on the test split, evaluation results, evaluation wall seconds)
    ("yolov2-tiny ×0.5, trained at 416, run at 416", SIZES / "detector_metrics.json", SIZES / "results_416.json", "416"),
    ("yolov2-tiny ×0.5, trained at 416, run at 320", SIZES / "detector_metrics.json", SIZES / "results_320.json", "320"),
    ("yolov2-tiny ×0.5, trained at 320, run at 320", HERE / "trained320" / "metrics.json",
     HERE / "trained320" / "results.json", "trained320"),
    ("yolov2-tiny-s16 ×0.5 recipe, trained at 416, run at 416", HERE / "recipe" / "metrics.json",
     HERE / "recipe416" / "results.json", "recipe416"),
    ("yolov2-tiny-s16 ×0.5 recipe, trained at 416, run at 320", HERE / "recipe" / "metrics.json",
     HERE / "recipe320" / "results.json", "recipe320"),
]
NAMES = {"downward": "π3", "frozen_detector": "π4", "proportional_detector": "π5"}


def _seconds() -> dict[str, float]:
    s = {}
    for f in (SIZES / "times.txt", HERE / "times.txt"):
        for line in f.read_text().splitlines():
            k, v = line.split(":")
            s[k.replace("size ", "").strip()] = float(v.split()[0])
    return s


def main():
    secs = _seconds()
    rows = []
    for label, metrics, results, key in RUNS:
        m = json.loads(metrics.read_text())
        # not policy_rows: 2026-12-16-detector-oracle-sizes keeps its evaluations' results.json renamed
        pols = json.loads(results.read_text())["policies"]
        steps = sum(p["views"] - p["episodes"] for p in pols)  # an episode's first view is its reset
        for i, p in enumerate(pols):
            # the detector's three columns, as one cell (as printed before: blank on a detector's later rows)
            head = (f"{label} | {m['AP']:.3f} / {m['per_class']['ripe']['AP50']:.3f} | "
                    f"{m['operating_point']['precision']:.3f} / {m['operating_point']['recall']:.3f}") if i == 0 else " | | "
            rate = f"{steps / secs[key]:.1f}" if i == 0 else ""
            rows.append([head, NAMES[p["policy"]], p["views"], f"{100 * p['false_reward_rate']:.1f} %",
                         f"{100 * p['missed_reward_rate']:.1f} %", f"{p['mean_return']:.2f}", rate])
    print(markdown_table(["detector", "test AP / ripe AP50", "test ripe P / R at 0.6", "policy", "views",
                          "false-reward rate", "missed-reward rate", "mean return", "steps/s (wall)"], rows))

if __name__ == "__main__":
    main()
