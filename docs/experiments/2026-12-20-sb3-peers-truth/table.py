"""The tables of docs/experiments/2026-12-20-sb3-peers-truth.md, from the files in this folder.

    python docs/experiments/2026-12-20-sb3-peers-truth/table.py
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from berryrl import rlstats  # noqa: E402
from berryrl.report import markdown_table  # noqa: E402


def runs() -> str:
    rows = []
    for d in sorted((HERE / "agents").iterdir()):
        name, seed = d.name.rsplit("-s", 1)
        if (d / "summary.json").exists():  # a stable-baselines3 peer
            s = json.loads((d / "summary.json").read_text())
            steps, minutes, episodes, checkpoint = s["steps"], s["minutes"], s["episodes"], "last (model.zip)"
        else:  # berryrl train
            prog = list(csv.DictReader(open(d / "progress.csv")))
            val = list(csv.DictReader(open(d / "validation.csv")))  # its last row: the final checkpoint's step
            steps, minutes, episodes = int(val[-1]["step"]), float(prog[-1]["wall"]) / 60, int(prog[-1]["episode"])
            best = max(val, key=lambda r: float(r["mean_return"]))
            checkpoint = f"best.pt (step {best['step']}, validation {float(best['mean_return']):.2f})"
        res = {r["policy"]: r for r in csv.DictReader(open(HERE / "eval" / d.name / "results.csv"))}["agent"]
        rows.append([name, seed, steps, f"{minutes:.1f}", episodes, checkpoint, f"{float(res['mean_return']):.2f}",
                     f"{float(res['mean_steps_to_reward']):.2f}", f"{float(res['share_without_reward']):.0%}"])
    return markdown_table(["row", "seed", "steps", "minutes (to the last episode)", "episodes", "checkpoint evaluated",
                           "test mean return", "steps to first reward", "no reward"], rows)


def stats(folder: str) -> str:
    return rlstats.table(json.loads((HERE / folder / "stats.json").read_text()))


if __name__ == "__main__":
    for title, f in (("every run", runs), ("against the baselines", lambda: stats("stats")),
                     ("against the peers", lambda: stats("stats-peers")),
                     ("seeds 0-2, against the baselines", lambda: stats("stats-3seeds")),
                     ("seeds 0-2, against the peers", lambda: stats("stats-peers-3seeds"))):
        try:
            print(f"## {title}\n\n{f()}\n")
        except (OSError, ValueError, KeyError) as e:
            print(f"## {title}\n\n(not measured yet: {e})\n")
