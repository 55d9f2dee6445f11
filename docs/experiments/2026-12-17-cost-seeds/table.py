"""The tables of 2026-12-17-cost-seeds.md: what the detector's errors cost our agent, over three training
seeds, from this record's evaluations and the seed-0 ones of 2026-12-17-reproduce-cpu-one-run.

    python docs/experiments/2026-12-17-cost-seeds/table.py
"""
import statistics as st
from pathlib import Path

from berryrl.report import episodes_by_plant, markdown_table, policy_rows
from berryrl.stats import mean_ci95

HERE = Path(__file__).resolve().parent
RUN = HERE.parent / "2026-12-17-reproduce-cpu-one-run"  # seed 0 of both agents, the headline's seeds 1 and 2
TRAINED = {"detector": "ours", "truth": "ours-truth"}


def _folder(name: str) -> Path:
    """An evaluation folder: this record's or the reproduce run's."""
    return next(d / "eval" / name for d in (HERE, RUN) if (d / "eval" / name / "results.json").exists())


def _agent(name: str) -> dict:
    return policy_rows(_folder(name))["agent"]


def _returns(name: str) -> dict[int, float]:
    return {p: e.ret for p, e in episodes_by_plant(_folder(name), "agent").items()}


def main():
    rows = []
    lost = {k: [] for k in TRAINED}
    for trained, stem in TRAINED.items():
        for seed in (0, 1, 2):
            t, d = _agent(f"{stem}-s{seed}-truth"), _agent(f"{stem}-s{seed}-detector")
            rt, rd = _returns(f"{stem}-s{seed}-truth"), _returns(f"{stem}-s{seed}-detector")
            assert rt.keys() == rd.keys(), "the two evaluations must visit the same plants"
            m, ci = mean_ci95([rd[p] - rt[p] for p in rt])
            lost[trained].append(1 - d["mean_return"] / t["mean_return"])
            rows.append([trained, seed, f"{t['mean_return']:.2f} ± {t['return_ci95']:.2f}, {t['mean_steps_to_reward']:.2f}",
                         f"{d['mean_return']:.2f} ± {d['return_ci95']:.2f}, {d['mean_steps_to_reward']:.2f}",
                         f"{100 * d['false_reward_rate']:.1f} % / {100 * d['missed_reward_rate']:.1f} %",
                         f"{m:+.2f} ± {ci:.2f}", f"{100 * lost[trained][-1]:.1f} %"])
    print(markdown_table(["trained with", "seed", "evaluated with truth: return (95 %), steps",
                          "with the detector: return (95 %), steps", "false / missed rewards on its views (detector)",
                          "detector − truth, plant by plant (95 %)", "return lost"], rows))
    print()
    rows = []
    for trained, stem in TRAINED.items():
        diffs = []
        for seed in (0, 1, 2):
            rt, rd = _returns(f"{stem}-s{seed}-truth"), _returns(f"{stem}-s{seed}-detector")
            diffs += [rd[p] - rt[p] for p in rt]
        m, ci = mean_ci95(diffs)
        rows.append([trained, " / ".join(f"{100 * x:.1f} %" for x in lost[trained]),
                     f"{100 * st.mean(lost[trained]):.1f} ± {100 * st.stdev(lost[trained]):.1f} %", f"{m:+.2f} ± {ci:.2f}"])
    print(markdown_table(["trained with", "return lost with the detector, per seed", "mean ± sd over the seeds",
                          "pooled (all 300 plant pairs): detector − truth (95 %)"], rows))


if __name__ == "__main__":
    main()
