"""val AP and AP50 by epoch and by minute of training, for several berrydet runs (a run folder or its
results.csv). Usage: python curves.py OUT.png LABEL=RUN ..."""
import sys
from pathlib import Path

from matplotlib.figure import Figure

from berryrl.report import read_csv

out = Path(sys.argv[1]); runs = sys.argv[2:]
fig = Figure(figsize=(10, 3.6)); axes = fig.subplots(1, 2)
for spec in runs:
    label, path = spec.split("=", 1)
    path = Path(path)
    rows = read_csv(path / "results.csv" if path.is_dir() else path)
    ep = [int(r["epoch"]) for r in rows]
    mins, t = [], 0.0
    for r in rows:
        t += float(r["train_s"]) / 60; mins.append(t)
    for ax, x in zip(axes, (ep, mins)):
        ax.plot(x, [float(r["val_AP"]) for r in rows], "o-", label=f"{label}: AP")
        ax.plot(x, [float(r["val_AP50"]) for r in rows], "s--", label=f"{label}: AP50")
axes[0].set_xlabel("epoch"); axes[1].set_xlabel("minutes of training (validation excluded)")
for ax in axes:
    ax.set_ylabel("validation AP"); ax.grid(alpha=0.3); ax.set_ylim(0, 1)
axes[1].legend(fontsize=7, loc="lower right")
fig.tight_layout(); fig.savefig(out, dpi=110)
print("wrote", out)
