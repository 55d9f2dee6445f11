"""The tables of docs/experiments/2026-12-18-rl-protocol.md, from the files in this folder.

    python docs/experiments/2026-12-18-rl-protocol/table.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from berryrl import rlstats  # noqa: E402
from berryrl.report import markdown_table, policy_rows  # noqa: E402


def oracles() -> str:
    rows = []
    for name in ("yolov2-320", "s8-320"):
        r = policy_rows(HERE / "oracle" / name)
        tp = sum(x["views_both_reward"] for x in r.values())
        fp = sum(x["views_false_reward"] for x in r.values())
        fn = sum(x["views_missed_reward"] for x in r.values())
        rows.append([name, sum(x["views"] for x in r.values()), tp, fp, fn, f"{fp / (tp + fp):.3f}", f"{fn / (tp + fn):.3f}",
                     f"{2 * tp / (2 * tp + fp + fn):.3f}",
                     " / ".join(f"{r[p]['mean_return']:.2f}" for p in rlstats_baselines())])
    return markdown_table(["oracle", "views", "both reward", "false rewards", "missed rewards", "false-reward rate",
                           "missed-reward rate", "F1 against the truth", "π1 / π2 / π3 / π4 / π5 mean return"], rows)


def rlstats_baselines():
    from berryrl.stats import BASELINES

    return BASELINES


def rule() -> str:
    best = rlstats.load_row("best", sorted(str(p) for p in (HERE / "rule").glob("ours-s*-best")))
    last = rlstats.load_row("last", sorted(str(p) for p in (HERE / "rule").glob("ours-s*-agent")))
    rows = []
    for i, s in enumerate(best.seeds):
        b, a = best.scores["return"][i], last.scores["return"][i]
        rows.append([s, f"{b.mean():.2f}", f"{a.mean():.2f}", f"{a.mean() - b.mean():+.2f}"])
    d, (lo, hi) = rlstats.bootstrap([last.scores["return"], best.scores["return"]], lambda u, v: u.mean() - v.mean(),
                                    paired_runs=True)
    rows.append([f"{best.runs} seeds pooled", f"{best.scores['return'].mean():.2f}", f"{last.scores['return'].mean():.2f}",
                 f"{d:+.2f} [{lo:+.2f}, {hi:+.2f}]"])
    return markdown_table(["seed", "best.pt", "agent.pt (last)", "last − best (95 % stratified bootstrap, seeds paired)"],
                          rows)


def test() -> str:
    return rlstats.table(json.loads((HERE / "test" / "stats" / "stats.json").read_text()))


if __name__ == "__main__":
    for title, f in (("oracle candidates", oracles), ("checkpoint rule", rule), ("final test", test)):
        try:
            print(f"## {title}\n\n{f()}\n")
        except (OSError, ValueError, KeyError) as e:
            print(f"## {title}\n\n(not measured yet: {e})\n")
