"""The table of 2026-12-17-best-or-last-checkpoint.md: each agent's best checkpoint (`best.pt`, the
highest validation return on 6 plants) against its last one (`agent.pt`), on the same 100 evaluation
plants with the detector as the oracle. The best checkpoints' evaluations and every validation.csv are
those of 2026-12-17-reproduce-cpu-from-empty and 2026-12-17-paper-agent-seeds; the last checkpoints'
are this record's.

    python docs/experiments/2026-12-17-best-or-last-checkpoint/table.py
"""
import statistics as st
from pathlib import Path

from berryrl.report import episodes_by_plant, markdown_table, policy_rows, read_csv
from berryrl.stats import mean_ci95

HERE = Path(__file__).resolve().parent
RUN = HERE.parent / "2026-12-17-reproduce-cpu-from-empty"
SEEDS = HERE.parent / "2026-12-17-paper-agent-seeds"
# agent: the record whose agents/ and eval/ hold its training files and best checkpoint's evaluation
AGENTS = {"paper-s0": RUN, "paper-s1": SEEDS, "paper-s2": SEEDS,
          "ours-s0": RUN, "ours-s1": RUN, "ours-s2": RUN, "ours-truth-s0": RUN}


def _returns(folder: Path) -> dict[int, float]:
    return {p: e.ret for p, e in episodes_by_plant(folder, "agent").items()}


def _validation(agent: str) -> tuple[tuple[int, float], tuple[int, float]]:
    """(step, return) of the best validation (the first of equals, as training keeps it) and of the last."""
    rows = [(int(r["step"]), float(r["mean_return"])) for r in read_csv(AGENTS[agent] / "agents" / agent / "validation.csv")]
    best = max(rows, key=lambda r: r[1])  # max keeps the first of equal values
    return best, rows[-1]


def main():
    rows = []
    best_all, last_all = {}, {}
    for agent, rec in AGENTS.items():
        (bs, bv), (ls, lv) = _validation(agent)
        b_dir = rec / "eval" / f"{agent}-detector"
        b = policy_rows(b_dir)["agent"]
        if bs == ls:  # the best checkpoint is the last one: one evaluation
            l_dir, l = b_dir, b
        else:
            l_dir = HERE / "eval" / f"{agent}-last-detector"
            l = policy_rows(l_dir)["agent"]
        rb, rl = _returns(b_dir), _returns(l_dir)
        m, ci = mean_ci95([rl[p] - rb[p] for p in rb]) if l_dir != b_dir else (0.0, 0.0)
        best_all[agent], last_all[agent] = b["mean_return"], l["mean_return"]
        rows.append([agent, f"{bv:.1f} at {bs}", f"{lv:.1f} at {ls}", f"{b['mean_return']:.2f} ± {b['return_ci95']:.2f}",
                     f"{l['mean_return']:.2f} ± {l['return_ci95']:.2f}",
                     "the same checkpoint" if l_dir == b_dir else f"{m:+.2f} ± {ci:.2f}"])
    print(markdown_table(["agent", "best: validation (6 plants) at step", "last: validation at step",
                          "best.pt on 100 plants (95 %)", "agent.pt on 100 plants (95 %)",
                          "last − best, plant by plant (95 %)"], rows))
    print()
    rows = []
    for label, names in (("the paper's agent, seeds 0–2", ["paper-s0", "paper-s1", "paper-s2"]),
                         ("our recipe, seeds 0–2", ["ours-s0", "ours-s1", "ours-s2"])):
        b = [best_all[n] for n in names]
        l = [last_all[n] for n in names]
        rows.append([label, f"{st.mean(b):.2f} ± {st.stdev(b):.2f}", f"{st.mean(l):.2f} ± {st.stdev(l):.2f}"])
    print(markdown_table(["agents", "best.pt: mean ± sd over the seeds", "agent.pt: mean ± sd over the seeds"], rows))


if __name__ == "__main__":
    main()
