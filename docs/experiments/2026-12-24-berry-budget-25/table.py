"""The per-seed table of docs/experiments/2026-12-24-berry-budget-25.md, from the files in this folder
(its pooled tables are copied from stats/ and test-stats-*/, berryrl stats' output).

    python docs/experiments/2026-12-24-berry-budget-25/table.py

A is the 8-minute preset berry of reproduce-cpu-five-seeds (its training files in that record's
run/agents/ours-sS), B the 25-minute agents of this record (agents/ours25-sS); val/A-sS and val/B-sS are
their evaluations on validation plants 30-79. A seed appears once both of its evaluations are here.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from berryrl.report import markdown_table, policy_rows, read_csv  # noqa: E402

A_AGENTS = HERE.parent / "2026-12-24-reproduce-cpu-five-seeds" / "run" / "agents"


def training(folder: Path) -> tuple[int, int, float]:
    """A run's steps (validation.csv's last row: the end of the run), and its best.pt's step and return
    on the validation plants it was chosen on (validation.csv: the highest mean return, the first of equals)."""
    val = read_csv(folder / "validation.csv")
    best = max(val, key=lambda r: float(r["mean_return"]))  # max keeps the first of equals
    return int(val[-1]["step"]), int(best["step"]), float(best["mean_return"])


def seeds() -> list[int]:
    return sorted(int(p.name[3:]) for p in (HERE / "val").glob("B-s*")
                  if (p / "results.json").exists() and (HERE / "val" / f"A-s{p.name[3:]}" / "results.json").exists())


def per_seed() -> str:
    rows, diffs = [], []
    for s in seeds():
        a_steps, a_best, a_best_ret = training(A_AGENTS / f"ours-s{s}")
        b_steps, b_best, b_best_ret = training(HERE / "agents" / f"ours25-s{s}")
        a = policy_rows(HERE / "val" / f"A-s{s}")["agent"]
        b = policy_rows(HERE / "val" / f"B-s{s}")["agent"]
        diffs.append(b["mean_return"] - a["mean_return"])
        rows.append([s, f"{a_steps} / {b_steps}", f"{a_best} / {b_best}", f"{a_best_ret:.2f} / {b_best_ret:.2f}",
                     f"{a['mean_return']:.2f} ± {a['return_ci95']:.2f}", f"{b['mean_return']:.2f} ± {b['return_ci95']:.2f}",
                     f"{diffs[-1]:+.2f}", f"{a['mean_steps_to_reward']:.2f} / {b['mean_steps_to_reward']:.2f}",
                     f"{a['false_reward_rate']:.3f} / {b['false_reward_rate']:.3f}"])
    header = ["seed", "steps A / B", "best.pt's step A / B", "its return on plants 0-29 A / B",
              "A on plants 30-79 (± 95 % over plants)", "B on plants 30-79 (± 95 % over plants)", "B − A",
              "steps to the first reward A / B", "false-reward rate A / B"]
    out = markdown_table(header, rows)
    if diffs:
        out += f"\n\nB − A by seed: mean {sum(diffs) / len(diffs):+.2f} over {len(diffs)} seeds; B higher in " \
               f"{sum(d > 0 for d in diffs)} of {len(diffs)}."
    return out


if __name__ == "__main__":
    print(per_seed())
