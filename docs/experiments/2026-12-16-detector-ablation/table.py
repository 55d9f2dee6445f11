"""The ablation table: each run's validation AP by epoch (results.csv) and its test metrics
(eval/metrics.json in a run folder, metrics.json in this record's copies).
Usage: python table.py RUNS_DIR NAME:LABEL ..."""
import json
import sys
from pathlib import Path

from berryrl.report import markdown_table, read_csv

root = Path(sys.argv[1])
rows = []
for arg in sys.argv[2:]:
    name, label = arg.split(":", 1)
    run = root / name
    hist = read_csv(run / "results.csv")
    m = json.loads((run / "eval" / "metrics.json" if (run / "eval").is_dir() else run / "metrics.json").read_text())
    pc, op = m["per_class"], m["operating_point"]
    small = lambda c: pc[c]["by_size"]["small"]["AP50"]  # noqa: E731
    val = " / ".join(f"{float(h['val_AP']):.3f}" for h in hist)
    rows.append([label, val, f"{m['AP']:.3f}", f"{m['AP50']:.3f}", f"{m['AP75']:.3f}", f"{pc['ripe']['AP50']:.3f}",
                 f"{pc['unripe']['AP50']:.3f}", f"{op['precision']:.3f} / {op['recall']:.3f}",
                 f"{small('ripe'):.2f} / {small('unripe'):.2f}"])
print(markdown_table(["change", "val AP, epoch 1 / 2", "test AP", "AP50", "AP75", "ripe AP50", "unripe AP50",
                      "ripe P / R at 0.6", "AP50 small ripe / unripe"], rows))
