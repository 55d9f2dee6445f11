"""The paper's evaluation: every policy on the same unseen plants, its two bar charts, trajectory
pictures and a fixation analysis.

Episode k of every policy runs on evaluation plant ``EVAL_PLANT_BASE + k`` (with ``plant_base=
VALID_PLANT_BASE``, ``berryrl eval --plants validation``: validation plant ``VALID_PLANT_BASE + k``, as
``ddpg.validate``) with the environment reset by seed ``seed + k`` (so the same lighting and pixel
noise stream) and the policy's own generator from ``SeedSequence([seed, 5, k])``: policies differ
only in what they do.

Per episode: return, length, the step of the first +R_detect (``first_reward``, -1 if none), whether it
terminated (left J), and the trajectory (theta, phi, reward per step).

Fixation (episodes longer than ``FIX_MIN_LENGTH`` = 50 steps; the paper judged it by eye): the episode
*fixates* when its last ``FIX_WINDOW`` = 25 camera positions all lie within ``FIX_RADIUS`` = 0.1 rad
(great-circle, on the hemisphere) of their mean direction: two steps at the full action bound, while an
unbiased random walk of 25 steps spreads about 0.2 rad. A fixation is *high-return* when at least half
of those 25 steps earned +R_detect, else *low-return*; the other long episodes have *no fixation*.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing as mp
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .env import EVAL_PLANT_BASE, rollout
from .errors import RLError

__all__ = ["EpisodeResult", "run_episode", "shortest_first_reward", "reward_map", "evaluate", "summarize", "fixation", "write_results", "plot_bars",
           "plot_trajectories", "headline", "summary_table", "PAPER", "FIX_MIN_LENGTH", "FIX_WINDOW", "FIX_RADIUS", "mean_ci95",
           "paired_first_reward", "paired_table", "read_episodes", "read_eval", "merge_evals", "OBSERVATION_OPTIONS"]

FIX_MIN_LENGTH = 50
FIX_WINDOW = 25
FIX_RADIUS = 0.1  # rad

BASELINES = ("random", "random_in_bounds", "downward", "frozen_detector", "proportional_detector")
LABELS = {"random": "π1 random", "random_in_bounds": "π2 random\nin bounds", "downward": "π3 downward",
          "frozen_detector": "π4 frozen\ndetector", "proportional_detector": "π5 proportional\ndetector",
          "agent": "agent", "hybrid": "hybrid"}

# The paper's reported figures (Sather & Zhang), for the README table beside ours.
PAPER = {
    "agent_return_over_random": 8.7,  # the agent's mean return / random's
    "agent_faster_than_best_baseline": 0.088,  # fewer timesteps until the first reward than the best baseline
    "fixation": {"high": 82, "low": 64, "none": 67, "long_episodes": 213},
}


@dataclass
class EpisodeResult:
    policy: str
    episode: int
    plant_id: int
    ret: float
    length: int
    first_reward: int  # step (1-based) of the first +R_detect, -1 if none
    terminated: bool
    trajectory: list = field(default_factory=list)  # [(theta, phi, reward)], the start pose first with reward 0


def run_episode(env, policy, k: int, seed: int, plant_base: int = EVAL_PLANT_BASE,
                until_first_reward: bool = False) -> EpisodeResult:
    """Policy ``policy`` on evaluation episode ``k`` (plant ``plant_base + k``: an evaluation plant, or
    with ``plant_base=VALID_PLANT_BASE`` a validation plant); ``until_first_reward`` as in ``rollout``."""
    policy.reset(np.random.default_rng(np.random.SeedSequence([seed, 5, k])))
    r = rollout(env, policy.act, seed + k, plant_base + k, until_first_reward)
    return EpisodeResult(policy.name, k, plant_base + k, r.ret, r.length, r.first_reward, r.terminated,
                         r.trajectory)


def _on_start_side(ws, rel0: float, dtheta: float) -> bool:
    """Whether the start's theta (``rel0`` above theta_min) plus ``dtheta`` stays in a partial theta
    range without crossing its gap (always on the full circle)."""
    return ws.full_circle or 0 <= rel0 + dtheta <= ws.theta_max - ws.theta_min


def shortest_first_reward(env, plant_id: int, max_steps: int = 20, grid: int = 2,
                          seed: int = 0) -> tuple[int, float, float, int]:
    """The fewest steps to a first +R_detect on plant ``plant_id`` for a policy that knows the reward
    map (an omniscient planner: a lower reference for any policy's ``first_reward``).

    A pose within Chebyshev distance k * action_bound of the start (in (theta, phi)) is reachable in
    exactly k steps along the straight line, which stays in J when the pose does (phi is an interval;
    theta wraps on the full circle, and on a partial range the pose is taken unwrapped, on the
    start's side of the gap).
    Poses are probed ring by ring, k = 1, 2, ... ``max_steps``, on a grid of spacing
    action_bound / ``grid`` (ring 1 includes the start: a standing step is rewarded there). Returns
    (k, theta, phi, probes) of the first rewarded grid pose, or (-1, nan, nan, probes) when none is
    found within ``max_steps``. Refining the grid by an integer factor can only lower k: a reward region
    narrower than the spacing can be missed, so k is exact up to the grid."""
    base = env.unwrapped
    base.reset(seed=seed, options={"plant_id": plant_id})
    cfg = base.config
    th0, ph0, d = base.theta, base.phi, cfg.action_bound / grid
    ws = base.workspace
    rel0 = (th0 - ws.theta_min) % (2 * math.pi)  # the start's theta above theta_min, unwrapped
    probes = 0
    for k in range(1, max_steps + 1):
        n, inner = k * grid, (k - 1) * grid if k > 1 else -1
        ring = [(i, j) for i in range(-n, n + 1) for j in range(-n, n + 1) if max(abs(i), abs(j)) > inner]
        ring.sort(key=lambda ij: (abs(ij[0]) + abs(ij[1]), ij))  # nearer offsets first: fewer probes on average
        for i, j in ring:
            th, ph = th0 + i * d, ph0 + j * d
            if not ws.contains(th, ph) or not _on_start_side(ws, rel0, i * d):
                continue
            probes += 1
            if base.probe(th, ph).confidence >= cfg.p_thresh:
                return k, th, ph, probes
    return -1, float("nan"), float("nan"), probes


def reward_map(env, plant_id: int, radius: int, seed: int = 0) -> tuple[np.ndarray, int]:
    """The reward map around j0 on plant ``plant_id`` (reset with ``seed``): whether the pose
    j0 + (i, j) * action_bound is rewarded, for i = -radius .. radius (theta) and j = j_min .. radius
    (phi, j_min the lowest offset inside J). Returns (mask of shape (2 radius + 1, radius - j_min + 1),
    j_min); ``mask[i + radius, j - j_min]``, poses outside J False. One probe per pose (the truth
    oracle answers as a step there would), so (2 r + 1)(r - j_min + 1) renders: an analysis tool."""
    base = env.unwrapped
    base.reset(seed=seed, options={"plant_id": plant_id})
    cfg, ws = base.config, base.workspace
    th0, ph0, d = base.theta, base.phi, cfg.action_bound
    j_min = -int(math.floor((ph0 - ws.phi_min) / d + 1e-9))
    rel0 = (th0 - ws.theta_min) % (2 * math.pi)
    mask = np.zeros((2 * radius + 1, radius - j_min + 1), bool)
    for i in range(-radius, radius + 1):
        if not _on_start_side(ws, rel0, i * d):
            continue
        for j in range(j_min, radius + 1):
            th, ph = th0 + i * d, ph0 + j * d
            if ws.contains(th, ph):
                mask[i + radius, j - j_min] = base.probe(th, ph).confidence >= cfg.p_thresh
    return mask, j_min


def fixation(ep: EpisodeResult, r_detect: float = 1.0) -> str | None:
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
    return "high" if np.mean(tail[:, 2] == r_detect) >= 0.5 else "low"


def mean_ci95(x) -> tuple[float, float]:
    """Mean and the half-width of its 95 % interval (Student t)."""
    x = np.asarray(x, float)
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), float("nan")
    from scipy import stats

    return float(x.mean()), float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))


def summarize(results: list[EpisodeResult], order: list[str] | None = None) -> list[dict]:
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
        })
    return rows


def paired_first_reward(results: list[EpisodeResult], a: str, b: str) -> dict:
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


# -- running many episodes ------------------------------------------------------------------------
_W: dict = {}


def _worker_init(make_env, make_policies):
    import torch

    torch.set_num_threads(1)
    _W["env"] = make_env()
    _W["policies"] = {p.name: p for p in make_policies(_W["env"])}


def _worker_run(task):
    name, k, seed, plant_base = task
    return run_episode(_W["env"], _W["policies"][name], k, seed, plant_base)


def evaluate(make_env: Callable, make_policies: Callable, names: list[str], episodes: int, seed: int = 0,
             workers: int = 1, progress: Callable | None = None, plant_base: int = EVAL_PLANT_BASE
             ) -> list[EpisodeResult]:
    """Every policy in ``names`` on episodes 0 .. episodes-1 (plants ``plant_base + k``: the evaluation
    plants, or with ``VALID_PLANT_BASE`` the validation plants). ``make_env()`` builds an environment and
    ``make_policies(env)`` the policies (both picklable for workers > 1). Results in (names, episode) order."""
    tasks = [(n, k, seed, plant_base) for n in names for k in range(episodes)]
    out = []
    if workers <= 1:
        _worker_init(make_env, make_policies)
        try:
            for t in tasks:
                out.append(_worker_run(t))
                if progress:
                    progress(out[-1])
        finally:
            _W["env"].close()
    else:
        ctx = mp.get_context("spawn")
        # a rendering process is replaced every 40 episodes: pybullet keeps removed shapes' memory
        with ctx.Pool(workers, _worker_init, (make_env, make_policies), maxtasksperchild=40) as pool:
            for r in pool.imap_unordered(_worker_run, tasks, chunksize=1):
                out.append(r)
                if progress:
                    progress(r)
    rank = {n: i for i, n in enumerate(names)}
    return sorted(out, key=lambda r: (rank[r.policy], r.episode))


# -- writing --------------------------------------------------------------------------------------
def write_results(out, results: list[EpisodeResult], rows: list[dict], meta: dict) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0]) if rows else ["policy"]
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    with open(out / "episodes.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["policy", "episode", "plant_id", "return", "length", "first_reward", "terminated", "fixation"])
        for r in results:
            fx = fixation(r)
            w.writerow([r.policy, r.episode, r.plant_id, f"{r.ret:.4f}", r.length, r.first_reward, r.terminated,
                        fx or ""])
    (out / "results.json").write_text(json.dumps({"meta": meta, "policies": rows, "paper": PAPER}, indent=2))
    (out / "trajectories.json").write_text(json.dumps(
        [{"policy": r.policy, "episode": r.episode, "plant_id": r.plant_id,
          "trajectory": [[round(a, 5), round(b, 5), c] for a, b, c in r.trajectory]} for r in results]))


# Environment options that change only what a policy observes, not the plants, the camera or the reward:
# evaluations that differ only in these ran the same episodes for every policy that does not look at them.
OBSERVATION_OPTIONS = ("image_size", "frame_stack", "previous_pose", "observe_confidence", "observe_boxes")


def read_episodes(path) -> list[EpisodeResult]:
    """The episodes of an ``episodes.csv`` written by ``write_results`` (without trajectories, so not
    for ``fixation``: the file has each one's)."""
    with open(path, newline="") as f:
        return [EpisodeResult(r["policy"], int(r["episode"]), int(r["plant_id"]), float(r["return"]),
                              int(r["length"]), int(r["first_reward"]), r["terminated"] == "True")
                for r in csv.DictReader(f)]


def read_eval(out) -> tuple[list[EpisodeResult], dict]:
    """An evaluation folder written by ``write_results``: its episodes (``read_episodes``) and its
    meta. Raises RLError naming the folder when it is not one."""
    out = Path(out)
    try:
        meta = json.loads((out / "results.json").read_text())["meta"]
        eps = read_episodes(out / "episodes.csv")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise RLError(f"{out} is not a berryrl eval folder (results.json and episodes.csv): {e}") from None
    return eps, meta


def _world(meta: dict) -> dict:
    """What decides an evaluation's episodes apart from the policies: seed, oracle, the plants
    (evaluation or validation), and the environment options other than the observation's (the render
    size defaulting to the image size)."""
    env = dict(meta.get("env") or {})
    if env.get("render_size") is None and meta.get("oracle") == "truth":
        env["render_size"] = env.get("image_size", 64)
    env = {k: v for k, v in env.items() if k not in OBSERVATION_OPTIONS}
    return {"seed": meta.get("seed"), "oracle": meta.get("oracle"), "plants": meta.get("plants", "evaluation"), **env}


def merge_evals(folders) -> list[EpisodeResult]:
    """The episodes of several ``berryrl eval`` folders that ran the same episodes (``_world``), so
    their policies can be compared plant by plant. A policy found in two folders must have the same
    first rewards on the plants both ran. Raises RLError naming what differs."""
    merged: dict[str, dict[int, EpisodeResult]] = {}
    first = None
    for folder in folders:
        eps, meta = read_eval(folder)
        w = _world(meta)
        if first is None:
            first = (folder, w)
        elif w != first[1]:
            diff = sorted(k for k in set(w) | set(first[1]) if w.get(k) != first[1].get(k))
            raise RLError(f"{folder} and {first[0]} did not run the same episodes (they differ in "
                          f"{', '.join(diff)})")
        for e in eps:
            have = merged.setdefault(e.policy, {}).get(e.plant_id)
            if have is not None and have.first_reward != e.first_reward:
                raise RLError(f"policy {e.policy!r} differs between the folders on plant {e.plant_id} "
                              f"(rename one, e.g. evaluate different agents in separate comparisons)")
            merged[e.policy][e.plant_id] = e
    return [e for pol in merged.values() for e in sorted(pol.values(), key=lambda r: r.plant_id)]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_bars(rows: list[dict], out) -> None:
    """The paper's two bar charts: avg_return.png and timesteps_to_reward.png (95 % intervals)."""
    plt = _plt()
    out = Path(out)
    names = [r["policy"] for r in rows]
    x = np.arange(len(rows))
    for key, ci, fname, ylabel in (("mean_return", "return_ci95", "avg_return.png", "mean return"),
                                   ("mean_steps_to_reward", "steps_ci95", "timesteps_to_reward.png",
                                    "mean timesteps until the first reward")):
        fig, ax = plt.subplots(figsize=(1.2 * len(rows) + 2, 4))
        vals = [r[key] for r in rows]
        errs = [0 if not np.isfinite(r[ci]) else r[ci] for r in rows]
        colors = ["tab:orange" if n in ("agent", "hybrid") else "tab:blue" for n in names]
        ax.bar(x, vals, yerr=errs, capsize=4, color=colors)
        for i, r in enumerate(rows):
            label = f"{r[key]:.1f}"
            if key == "mean_steps_to_reward":
                label += f"\n({100 * r['share_without_reward']:.0f}% none)"
            ax.annotate(label, (i, vals[i] if np.isfinite(vals[i]) else 0), ha="center", va="bottom",
                        fontsize=8, xytext=(0, 3), textcoords="offset points")
        ax.set_xticks(x, [LABELS.get(n, n) for n in names], fontsize=8)
        ax.set_ylabel(ylabel)
        ax.axhline(0, color="k", lw=0.6)
        ax.grid(axis="y", alpha=0.3)
        ax.set_title(f"{ylabel} over {rows[0]['episodes']} unseen plants (95 % interval)", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / fname, dpi=120)
        plt.close(fig)


def plot_trajectories(results: list[EpisodeResult], policy: str, path, plant_for: Callable | None = None,
                      episodes: int = 4, radius: float = 0.35) -> None:
    """The paper's trajectory figure: camera positions on the hemisphere over the plant, a star for
    each +R_detect step, a circle otherwise; ``plant_for(plant_id)`` gives the plant to draw."""
    plt = _plt()
    eps = [r for r in results if r.policy == policy][:episodes]
    if not eps:
        return
    n = len(eps)
    fig = plt.figure(figsize=(4 * n, 4.2))
    u, v = np.mgrid[-math.pi:math.pi:40j, 0:math.pi / 2:12j]
    for i, ep in enumerate(eps):
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        ax.plot_wireframe(radius * np.sin(v) * np.cos(u), radius * np.sin(v) * np.sin(u), radius * np.cos(v),
                          color="0.85", lw=0.4)
        if plant_for is not None:
            plant = plant_for(ep.plant_id)
            for b in plant.berries:
                c = "red" if b.stage_info.category_id == 2 else ("yellowgreen" if b.stage_info.name == "green" else "pink")
                ax.scatter(*b.center, color=c, s=max(4.0, (b.radius * 900) ** 2 / 10), depthshade=False)
            for ls in plant.leaf_stems:
                ax.plot(*np.asarray(ls.path).T, color="green", lw=0.5, alpha=0.5)
        t = np.array(ep.trajectory)
        th, ph, rw = t[:, 0], t[:, 1], t[:, 2]
        P = radius * np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], 1)
        ax.plot(P[:, 0], P[:, 1], P[:, 2], color="0.4", lw=0.8)
        hit = rw > 0
        ax.scatter(*P[~hit].T, marker="o", s=8, color="tab:blue", depthshade=False)
        ax.scatter(*P[hit].T, marker="*", s=40, color="gold", edgecolor="k", linewidths=0.3, depthshade=False)
        ax.scatter(*P[0], marker="^", s=40, color="k", depthshade=False)
        ax.set_title(f"{policy}, plant {ep.episode}: return {ep.ret:.1f}", fontsize=9)
        ax.set_box_aspect((1, 1, 0.55))
        lim = radius * 1.05
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_zlim(0, lim)
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)




def headline(rows: list[dict], results: list[EpisodeResult] | None = None) -> dict:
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


def summary_table(rows: list[dict]) -> str:
    """A Markdown table of the per-policy figures."""
    lines = ["| policy | mean return (95 %) | steps to first reward (95 %) | no reward | long eps: high / low / no fixation |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['policy']} | {r['mean_return']:.2f} ± {r['return_ci95']:.2f} | "
                     f"{r['mean_steps_to_reward']:.1f} ± {r['steps_ci95']:.1f} | {100 * r['share_without_reward']:.0f} % | "
                     f"{r['fixation_high']} / {r['fixation_low']} / {r['fixation_none']} of {r['long_episodes']} |")
    return "\n".join(lines)


def paired_table(rows: list[dict]) -> str:
    """A Markdown table of ``paired_first_reward`` results, one policy against each of the others."""
    a = rows[0]["a"] if rows else "policy"
    lines = [f"| {a} vs | plants both reward | {a} steps | other's steps | difference (95 %) | "
             f"{a} faster / other faster / tie | only {a} / only other rewards |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['b']} | {r['plants_both_reward']} of {r['plants']} | {r['a_mean_steps']:.2f} | "
                     f"{r['b_mean_steps']:.2f} | {r['mean_difference']:+.2f} ± {r['difference_ci95']:.2f} | "
                     f"{r['a_faster']} / {r['b_faster']} / {r['ties']} | {r['only_a_rewards']} / {r['only_b_rewards']} |")
    return "\n".join(lines)


def _asdict(r: EpisodeResult) -> dict:  # pragma: no cover - convenience for notebooks
    return asdict(r)
