"""The tables of 2026-12-17-reproduce-cpu-one-run.md, from this record's files and 2026-12-16-reproduce-cpu's.

    python docs/experiments/2026-12-17-reproduce-cpu-one-run/table.py
"""
import json
import statistics as st
from pathlib import Path

from berryrl.report import markdown_table, policy_rows

HERE = Path(__file__).resolve().parent
RUNS = {"2026-12-17 (one run)": HERE, "2026-12-16": HERE.parent / "2026-12-16-reproduce-cpu"}
NAMES = {"random": "π1 random", "random_in_bounds": "π2 random in bounds", "downward": "π3 downward",
         "frozen_detector": "π4 frozen detector", "proportional_detector": "π5 proportional detector"}


def _load(d):
    rep = json.loads((d / "report.json").read_text())
    stages = {p.stem: json.loads(p.read_text()) for p in (d / "stages").glob("*.json") if "partial" not in p.stem}
    return rep, stages


def main(runs=RUNS, paper_label="the paper's agent (8 min)"):
    """Print the tables for ``runs`` (label: record folder), the first one's stage times."""
    data = {k: _load(d) for k, d in runs.items()}
    keys = list(runs)
    stages = data[keys[0]][1]  # the 2026-12-16 run was resumed: its stage times are not a run's
    rows = [[s, f"{stages[s]['minutes']:.1f}"] for s in ("dataset", "detector", "agents", "evaluations", "report")]
    rows.append(["all", f"{sum(v['minutes'] for v in stages.values()):.1f}"])
    print(markdown_table(["stage", "minutes"], rows) + "\n")
    rows = [[label] + [f(data[k][0]["detector"]) for k in keys] for label, f in (
        ("AP / AP50 / AP75", lambda r: f"{r['AP']:.3f} / {r['AP50']:.3f} / {r['AP75']:.3f}"),
        ("ripe / unripe AP50", lambda r: f"{r['per_class']['ripe']['AP50']:.3f} / {r['per_class']['unripe']['AP50']:.3f}"),
        ("ripe P / R at 0.6", lambda r: f"{r['operating_point']['precision']:.3f} / {r['operating_point']['recall']:.3f}"))]
    print(markdown_table(["detector (test split)", *keys], rows))
    print()
    policies = [("baselines-detector", p, NAMES[p]) for p in NAMES] + [
        ("paper-s0-detector", "agent", paper_label), ("paper-s0-detector", "hybrid", "its hybrid"),
        ("ours-s0-detector", "agent", "our agent, seed 0 (8 min)"), ("ours-s0-detector", "hybrid", "its hybrid")]
    rows = []
    for folder, pol, name in policies:
        cells = []
        for k in keys:
            e = policy_rows(runs[k] / "eval" / folder)[pol]
            fm = "" if e.get("false_reward_rate") is None else f"{100 * e['false_reward_rate']:.1f} % / {100 * e['missed_reward_rate']:.1f} %"
            cells.append(f"{e['mean_return']:.2f} ± {e['return_ci95']:.2f}, {e['mean_steps_to_reward']:.2f}, "
                         f"{100 * e['share_without_reward']:.0f} %, {fm}")
        rows.append([name, *cells])
    print(markdown_table(["policy (detector oracle)", *(f"{k}: return (95 %), steps, no reward, false / missed" for k in keys)],
                         rows))
    print()
    rows = [[f"seed {i}"] + [f"{data[k][0]['seeds'][i]['agent_return']:.2f}, {data[k][0]['seeds'][i]['agent_steps']:.2f} steps"
                             for k in keys] for i in range(3)]
    rows.append(["mean ± sd"] + [
        f"{st.mean(s['agent_return'] for s in data[k][0]['seeds']):.2f} ± {st.stdev(s['agent_return'] for s in data[k][0]['seeds']):.2f}, "
        f"{st.mean(s['agent_steps'] for s in data[k][0]['seeds']):.2f} ± {st.stdev(s['agent_steps'] for s in data[k][0]['seeds']):.2f} steps" for k in keys])
    print(markdown_table(["seeds of our agent", *keys], rows) + "\n")
    rows = []
    for c in data[keys[0]][0]["cost"]:
        cells = []
        for k in keys:
            m = next(x for x in data[k][0]["cost"] if (x["policy"], x["trained"], x["evaluated"]) == (c["policy"], c["trained"], c["evaluated"]))
            cells.append(f"{m['mean_return']:.2f} ± {m['return_ci95']:.2f}, {m['mean_steps_to_reward']:.2f} steps")
        rows.append([f"{c['policy']}, {c['trained']}, {c['evaluated']}", *cells])
    rows.append(["truth-trained agent's return lost with the detector"] + [
        f"{100 * data[k][0]['truth_agent_return_lost_with_detector']:.1f} %" for k in keys])
    print(markdown_table(["cost: policy, trained, evaluated", *keys], rows))


if __name__ == "__main__":
    main()
