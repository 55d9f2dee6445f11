"""The paper's statistics over evaluated episodes: per-policy summaries with 95 % intervals, fixation,
plant-by-plant comparisons and the paper's headline comparisons.

Fixation (episodes longer than ``FIX_MIN_LENGTH`` = 50 steps; the paper judged it by eye): the episode
*fixates* when its last ``FIX_WINDOW`` = 25 camera positions all lie within ``FIX_RADIUS`` = 0.1 rad
(great-circle, on the hemisphere) of their mean direction: two steps at the full action bound, while an
unbiased random walk of 25 steps spreads about 0.2 rad. A fixation is *high-return* when at least half
of those 25 steps were rewarded (``berryrl.episode``), else *low-return*; the other long episodes have
*no fixation*.
"""

from __future__ import annotations

import math

import numpy as np

from .episode import Episode

__all__ = ["FIX_MIN_LENGTH", "FIX_WINDOW", "FIX_RADIUS", "BASELINES", "PAPER", "fixation", "mean_ci95", "summarize", "oracle_agreement",
           "paired_first_reward", "headline"]

FIX_MIN_LENGTH = 50
FIX_WINDOW = 25
FIX_RADIUS = 0.1  # rad

BASELINES = ("random", "random_in_bounds", "downward", "frozen_detector", "proportional_detector")

# The paper's reported figures (Sather & Zhang), beside ours in the reports.
PAPER = {
    "agent_return_over_random": 8.7,  # the agent's mean return / random's
    "agent_faster_than_best_baseline": 0.088,  # fewer timesteps until the first reward than the best baseline
    "fixation": {"high": 82, "low": 64, "none": 67, "long_episodes": 213},
}


def fixation(ep: Episode) -> str | None:
    """"high", "low" or "none" for an episode longer than FIX_MIN_LENGTH steps; None for shorter ones."""
    if ep.length <= FIX_MIN_LENGTH:
        return None
    tail = np.array(ep.trajectory[-FIX_WINDOW:])
    th, ph = tail[:, 0], tail[:, 1]
    v = np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], 1)
    m = v.mean(0)
    m /= np.linalg.norm(m)
    ang = np.arccos(np.clip(v @ m, -1.0, 1.0))
    if ang.max() > FIX_RADIUS:
        return "none"
    return "high" if np.mean(tail[:, 3] > 0) >= 0.5 else "low"


def mean_ci95(x) -> tuple[float, float]:
    """Mean and the half-width of its 95 % interval (Student t)."""
    x = np.asarray(x, float)
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), float("nan")
    from scipy.special import stdtrit  # Student t's quantile (scipy.stats.t.ppf's, without scipy.stats' import)

    return float(x.mean()), float(stdtrit(x.size - 1, 0.975) * x.std(ddof=1) / math.sqrt(x.size))


def summarize(results: list[Episode], order: list[str] | None = None) -> list[dict]:
    """One row per policy: mean return +- 95 %, mean steps to the first reward (episodes without one
    excluded, and their share), episode length, share terminated, fixation counts."""
    names = order or sorted({r.policy for r in results})
    rows = []
    for name in names:
        eps = [r for r in results if r.policy == name]
        if not eps:
            continue
        mr, ci = mean_ci95([e.ret for e in eps])
        firsts = [e.first_reward for e in eps if e.first_reward > 0]
        mf, cif = mean_ci95(firsts)
        fx = [fixation(e) for e in eps]
        rows.append({
            "policy": name, "episodes": len(eps), "mean_return": mr, "return_ci95": ci,
            "mean_steps_to_reward": mf, "steps_ci95": cif, "episodes_without_reward": len(eps) - len(firsts),
            "share_without_reward": (len(eps) - len(firsts)) / len(eps),
            "mean_length": float(np.mean([e.length for e in eps])),
            "share_terminated": float(np.mean([e.terminated for e in eps])),
            "long_episodes": sum(f is not None for f in fx), "fixation_high": fx.count("high"),
            "fixation_low": fx.count("low"), "fixation_none": fx.count("none"),
            **oracle_agreement(eps),
        })
    return rows


def oracle_agreement(eps: list[Episode]) -> dict:
    """The oracle's verdicts against the truth's over every view the episodes visited (``Episode.views``):
    views, the counts, the false-reward rate (rewarded views the truth would not reward: 1 - precision)
    and the missed-reward rate (views the truth rewards that the oracle does not: 1 - recall)."""
    tp, fp, fn, tn = (int(sum(e.views[i] for e in eps)) for i in range(4))
    return {"views": tp + fp + fn + tn, "views_both_reward": tp, "views_false_reward": fp,
            "views_missed_reward": fn, "false_reward_rate": fp / (tp + fp) if tp + fp else float("nan"),
            "missed_reward_rate": fn / (tp + fn) if tp + fn else float("nan")}


def paired_first_reward(results: list[Episode], a: str, b: str) -> dict:
    """Policies ``a`` and ``b`` on the plants both reward (paired by plant): the mean steps to the first
    reward of each there, the mean of the per-plant differences a - b with its 95 % interval, on how
    many plants each is the faster, and how many plants only one of them rewards.

    The paper's metric (``summarize``'s mean_steps_to_reward) leaves out each policy's own episodes
    without a reward, so a policy that gives up on the hard plants is measured on easier ones; on the
    plants both reward, the two are measured on the same plants."""
    fa = {r.plant_id: r.first_reward for r in results if r.policy == a}
    fb = {r.plant_id: r.first_reward for r in results if r.policy == b}
    shared = sorted(set(fa) & set(fb))
    both = [p for p in shared if fa[p] > 0 and fb[p] > 0]
    d = [fa[p] - fb[p] for p in both]
    md, cid = mean_ci95(d)
    return {"a": a, "b": b, "plants": len(shared), "plants_both_reward": len(both),
            "a_mean_steps": float(np.mean([fa[p] for p in both])) if both else float("nan"),
            "b_mean_steps": float(np.mean([fb[p] for p in both])) if both else float("nan"),
            "mean_difference": md, "difference_ci95": cid,
            "a_faster": sum(x < 0 for x in d), "b_faster": sum(x > 0 for x in d), "ties": sum(x == 0 for x in d),
            "only_a_rewards": sum(fa[p] > 0 >= fb[p] for p in shared),
            "only_b_rewards": sum(fb[p] > 0 >= fa[p] for p in shared)}


def headline(rows: list[dict], results: list[Episode] | None = None) -> dict:
    """The paper's comparisons: the agent's return over random's, how much faster the agent reaches its
    first reward than the best baseline (relative), and the paper's two claims as targets: the agent beats every
    baseline on mean timesteps until the first reward, the hybrid beats every baseline on mean return.
    With ``results``, also the agent against that fastest baseline on the plants both reward
    (``paired_first_reward``)."""
    by = {r["policy"]: r for r in rows}
    base = [by[n] for n in BASELINES if n in by]
    out: dict = {}
    if "agent" in by and "random" in by and by["random"]["mean_return"] != 0:
        out["agent_return_over_random"] = by["agent"]["mean_return"] / by["random"]["mean_return"]
    # a baseline never rewarded has no mean steps (NaN): it cannot be the fastest, and an agent that is
    # rewarded at all beats it; an agent never rewarded beats none
    timed = [r for r in base if math.isfinite(r["mean_steps_to_reward"])]
    if "agent" in by and timed:
        agent_steps = by["agent"]["mean_steps_to_reward"]
        best = min(timed, key=lambda r: r["mean_steps_to_reward"])
        out["best_baseline_steps"] = {"policy": best["policy"], "steps": best["mean_steps_to_reward"]}
        out["agent_faster_than_best_baseline"] = 1.0 - agent_steps / best["mean_steps_to_reward"]
        out["agent_beats_every_baseline_on_steps"] = math.isfinite(agent_steps) and all(
            agent_steps < r["mean_steps_to_reward"] for r in timed)
        if results is not None:
            out["agent_vs_fastest_baseline_on_plants_both_reward"] = paired_first_reward(
                results, "agent", best["policy"])
    if "hybrid" in by and base:
        best = max(base, key=lambda r: r["mean_return"])
        out["best_baseline_return"] = {"policy": best["policy"], "return": best["mean_return"]}
        out["hybrid_beats_every_baseline_on_return"] = all(by["hybrid"]["mean_return"] > r["mean_return"] for r in base)
    return out
