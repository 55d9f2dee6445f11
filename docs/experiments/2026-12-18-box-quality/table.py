"""The screening table: each run's validation AP by epoch (results.csv), its training minutes and its
validation metrics (eval-val/metrics.json in a run folder, NAME.val.json in this record's copies).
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
    hist = read_csv(run / "results.csv") if (run / "results.csv").is_file() else read_csv(root / f"{name}.results.csv")
    mf = run / "eval-val" / "metrics.json"
    m = json.loads((mf if mf.is_file() else root / f"{name}.val.json").read_text())
    pc, op = m["per_class"], m["operating_point"]
    small = lambda c: pc[c]["by_size"]["small"]["AP50"]  # noqa: E731
    val = " / ".join(f"{float(h['val_AP']):.3f}" for h in hist)
    minutes = sum(float(h["train_s"]) for h in hist) / 60
    rows.append([label, val, f"{m['AP']:.3f}", f"{m['AP50']:.3f}", f"{m['AP75']:.3f}", f"{pc['ripe']['AP50']:.3f}",
                 f"{pc['unripe']['AP50']:.3f}", f"{op['precision']:.3f} / {op['recall']:.3f}",
                 f"{small('ripe'):.2f} / {small('unripe'):.2f}", f"{minutes:.1f}"])
print(markdown_table(["run", "val AP by epoch", "val AP", "AP50", "AP75", "ripe AP50", "unripe AP50",
                      "ripe P / R at 0.6", "AP50 small ripe / unripe", "training min"], rows))
