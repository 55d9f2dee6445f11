"""The tables of 2026-12-17-paper-agent-seeds.md: the paper's agent of `berryrl reproduce --scale cpu`
over three training seeds, from this record's evaluations (seeds 1 and 2) and those of
2026-12-17-reproduce-cpu-from-empty (seed 0 and the baselines, on the same 100 plants):

    python docs/experiments/2026-12-17-paper-agent-seeds/table.py
"""
import statistics as st
from pathlib import Path

from berryrl.episode import Episode
from berryrl.report import episodes_by_plant, markdown_table, policy_rows, read_csv
from berryrl.stats import mean_ci95

HERE = Path(__file__).resolve().parent
RUN = HERE.parent / "2026-12-17-reproduce-cpu-from-empty"  # seed 0, the baselines
SEEDS = (0, 1, 2)
BASELINES = {"downward": "π3 downward", "frozen_detector": "π4 frozen detector",
             "proportional_detector": "π5 proportional detector"}


def _folder(name: str) -> Path:
    return next(d / "eval" / name for d in (HERE, RUN) if (d / "eval" / name / "results.json").exists())


def _row(name: str, policy: str) -> dict:
    return policy_rows(_folder(name))[policy]


def _episodes(name: str, policy: str) -> dict[int, Episode]:
    return episodes_by_plant(_folder(name), policy)


def _validation(seed: int) -> tuple[int, float, int]:
    """Best validation return, its step, and the steps trained, of a seed's training run."""
    d = (HERE if seed else RUN) / "agents" / f"paper-s{seed}"
    rows = read_csv(d / "validation.csv")
    best = max(rows, key=lambda r: float(r["mean_return"]))
    last = read_csv(d / "progress.csv")[-1]
    return int(best["step"]), float(best["mean_return"]), int(last["step"])


def main():
    rows = []
    ret, steps = [], []
    for s in SEEDS:
        a, h = _row(f"paper-s{s}-detector", "agent"), _row(f"paper-s{s}-detector", "hybrid")
        at, bv, n = _validation(s)
        ret.append(a["mean_return"])
        steps.append(a["mean_steps_to_reward"])
        rows.append([s, n, f"{bv:.1f} at {at}", f"{a['mean_return']:.2f} ± {a['return_ci95']:.2f}",
                     f"{a['mean_steps_to_reward']:.2f} ± {a['steps_ci95']:.2f}", f"{100 * a['share_without_reward']:.0f} %",
                     f"{h['mean_return']:.2f} ± {h['return_ci95']:.2f}",
                     f"{100 * a['false_reward_rate']:.1f} % / {100 * a['missed_reward_rate']:.1f} %"])
    print(markdown_table(["seed", "steps trained", "best validation (6 plants), at step", "return (95 %)",
                          "steps to first reward (95 %)", "no reward", "hybrid return (95 %)",
                          "false / missed rewards on its views"], rows))
    # the last row as printed before (its blank cells one space wide, which markdown_table's cells are not)
    print(f"| mean ± sd over the seeds | | | {st.mean(ret):.2f} ± {st.stdev(ret):.2f} "
          f"| {st.mean(steps):.2f} ± {st.stdev(steps):.2f} | | | |")
    print()
    # plant by plant: each plant's return averaged over the three seeds, against each baseline's on that plant
    agent = [_episodes(f"paper-s{s}-detector", "agent") for s in SEEDS]
    plants = sorted(agent[0])
    assert all(sorted(a) == plants for a in agent), "every seed must be evaluated on the same plants"
    mean_ret = {p: st.mean(a[p].ret for a in agent) for p in plants}
    rows = []
    for pol, label in BASELINES.items():
        b = _episodes("baselines-detector", pol)
        m, ci = mean_ci95([mean_ret[p] - b[p].ret for p in plants])
        fa, fb, d = [], [], []
        for a in agent:
            for p in plants:
                x, y = a[p].first_reward, b[p].first_reward
                if x > 0 and y > 0:
                    fa.append(x), fb.append(y), d.append(x - y)
        dm, dci = mean_ci95(d)
        rows.append([label, f"{_row('baselines-detector', pol)['mean_return']:.2f}", f"{m:+.2f} ± {ci:.2f}",
                     f"{st.mean(fa):.2f} vs {st.mean(fb):.2f} on {len(d)} plant-seeds, {dm:+.2f} ± {dci:.2f}"])
    print(markdown_table(["against", "baseline return", "the agent's (3-seed mean per plant) − baseline, plant by plant (95 %)",
                          ("steps to first reward on the plants both reward: agent vs baseline, difference (95 %), "
                           "pooled over seeds")], rows))


if __name__ == "__main__":
    main()
