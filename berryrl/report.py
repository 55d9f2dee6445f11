"""An evaluation folder: what ``berryrl eval`` writes and reads back, its charts and its tables.

``OUT/results.csv`` (one row per policy, ``stats.summarize``), ``results.json`` (its meta: agent,
oracle, plants, seed, environment options and the headline comparisons; the rows; the paper's
figures), ``episodes.csv`` (one row per episode: policy, episode, plant_id, return, length,
first_reward, terminated, fixation, and the oracle's verdicts against the truth's on the views it
visited: ``Episode.views``), ``trajectories.json`` (per episode the (theta, phi, reward,
rewarded) of every pose), the paper's two bar charts ``avg_return.png`` and
``timesteps_to_reward.png``, and ``trajectories_<policy>.png``. Every file is written atomically,
``results.json`` last. ``merge_evals`` joins folders that ran the same episodes, for ``berryrl compare``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Callable

import numpy as np

from berrydata.atomic import atomic_open, atomic_write_text

from .episode import Episode
from .errors import RLError
from .stats import PAPER, fixation

__all__ = ["write_results", "read_episodes", "read_eval", "merge_evals", "OBSERVATION_OPTIONS", "plot_bars",
           "plot_trajectories", "summary_table", "paired_table", "LABELS", "policy_rows", "episodes_by_plant", "read_csv",
           "markdown_table", "BASELINE_IMAGE_SIZE"]

LABELS = {"random": "π1 random", "random_in_bounds": "π2 random\nin bounds", "downward": "π3 downward",
          "frozen_detector": "π4 frozen\ndetector", "proportional_detector": "π5 proportional\ndetector",
          "agent": "agent", "hybrid": "hybrid"}


def write_results(out, results: list[Episode], rows: list[dict], meta: dict) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0]) if rows else ["policy"]
    with atomic_open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    with atomic_open(out / "episodes.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["policy", "episode", "plant_id", "return", "length", "first_reward", "terminated", "fixation",
                    *VIEW_COLUMNS])
        for r in results:
            fx = fixation(r)
            w.writerow([r.policy, r.episode, r.plant_id, f"{r.ret:.4f}", r.length, r.first_reward, r.terminated,
                        fx or "", *r.views])
    atomic_write_text(out / "trajectories.json", json.dumps(
        [{"policy": r.policy, "episode": r.episode, "plant_id": r.plant_id,
          "trajectory": [[round(a, 5), round(b, 5), c, bool(h)] for a, b, c, h in r.trajectory]} for r in results]))
    atomic_write_text(out / "results.json", json.dumps({"meta": meta, "policies": rows, "paper": PAPER}, indent=2))


# Environment options that change only what a policy observes, not the plants, the camera or the reward:
# evaluations that differ only in these ran the same episodes for every policy that does not look at them.
BASELINE_IMAGE_SIZE = 64  # the observation side of an evaluation without an agent: the baselines read only the oracle
OBSERVATION_OPTIONS = ("image_size", "frame_stack", "previous_pose", "observe_confidence", "observe_boxes")


VIEW_COLUMNS = ("views_both_reward", "views_false_reward", "views_missed_reward", "views_neither")  # Episode.views


def read_episodes(path) -> list[Episode]:
    """The episodes of an ``episodes.csv`` written by ``write_results`` (without trajectories, so not
    for ``fixation``: the file has each one's)."""
    with open(path, newline="") as f:
        return [Episode(r["policy"], int(r["episode"]), int(r["plant_id"]), float(r["return"]),
                        int(r["length"]), int(r["first_reward"]), r["terminated"] == "True", None,
                        [int(r.get(c) or 0) for c in VIEW_COLUMNS])
                for r in csv.DictReader(f)]


def read_eval(out) -> tuple[list[Episode], dict]:
    """An evaluation folder written by ``write_results``: its episodes (``read_episodes``) and its
    meta. Raises RLError naming the folder when it is not one."""
    out = Path(out)
    try:
        meta = json.loads((out / "results.json").read_text())["meta"]
        eps = read_episodes(out / "episodes.csv")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise RLError(f"{out} is not a berryrl eval folder (results.json and episodes.csv): {e}") from None
    return eps, meta


def policy_rows(folder) -> dict[str, dict]:
    """The per-policy rows of an evaluation folder's results.json (``write_results``), by policy name.
    Raises RLError naming the folder when it has none."""
    path = Path(folder) / "results.json"
    try:
        return {r["policy"]: r for r in json.loads(path.read_text())["policies"]}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise RLError(f"{folder} is not a berryrl eval folder ({path.name}: {e})") from None


def episodes_by_plant(folder, policy: str) -> dict[int, Episode]:
    """One policy's episodes of an evaluation folder (its episodes.csv), by plant id."""
    return {e.plant_id: e for e in read_episodes(Path(folder) / "episodes.csv") if e.policy == policy}


def read_csv(path) -> list[dict]:
    """The rows of a run folder's CSV log (progress.csv, validation.csv, results.csv) as dicts of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def markdown_table(header: list[str], rows: list[list]) -> str:
    """A GitHub markdown table: ``header`` and ``rows`` of cells (each cell as given, str() of it)."""
    lines = ["| " + " | ".join(map(str, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(str, r)) + " |" for r in rows]
    return "\n".join(lines)


def file_sha256(path) -> str:
    """The SHA-256 of a file (a detector oracle's, an agent's checkpoint, a stage's product): what identifies
    it, however its path is spelled."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _oracle_of(meta: dict, folder) -> str | None:
    """An evaluation's oracle: "truth", or its detector's content digest (``oracle_sha256``; for folders
    written before it was recorded, the digest of the file its path names, relative to the working
    directory or to a folder above the evaluation, else the path as written)."""
    oracle = meta.get("oracle")
    if oracle in (None, "truth"):
        return oracle
    if meta.get("oracle_sha256"):
        return "sha256:" + meta["oracle_sha256"]
    folder = Path(folder).resolve()
    for base in (Path.cwd(), *folder.parents):
        if (base / oracle).is_file():
            return "sha256:" + file_sha256(base / oracle)
    return oracle


def _world(meta: dict, folder=".") -> dict:
    """What decides an evaluation's episodes apart from the policies: seed, oracle (``_oracle_of``),
    the plants (evaluation or validation), and the environment options other than the observation's
    (the render size defaulting to the image size)."""
    env = dict(meta.get("env") or {})
    if env.get("render_size") is None and meta.get("oracle") == "truth":
        env["render_size"] = env.get("image_size", BASELINE_IMAGE_SIZE)
    env = {k: v for k, v in env.items() if k not in OBSERVATION_OPTIONS and v is not None}  # None: the default
    return {"seed": meta.get("seed"), "oracle": _oracle_of(meta, folder), "plants": meta.get("plants", "evaluation"), **env}


def merge_evals(folders) -> list[Episode]:
    """The episodes of several ``berryrl eval`` folders that ran the same episodes (``_world``), so
    their policies can be compared plant by plant. A policy found in two folders must have the same
    first rewards on the plants both ran. Raises RLError naming what differs."""
    merged: dict[str, dict[int, Episode]] = {}
    first = None
    for folder in folders:
        eps, meta = read_eval(folder)
        w = _world(meta, folder)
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


def plot_bars(rows: list[dict], out) -> None:
    """The paper's two bar charts: avg_return.png and timesteps_to_reward.png (95 % intervals)."""
    from matplotlib.figure import Figure

    out = Path(out)
    names = [r["policy"] for r in rows]
    x = np.arange(len(rows))
    for key, ci, fname, ylabel in (("mean_return", "return_ci95", "avg_return.png", "mean return"),
                                   ("mean_steps_to_reward", "steps_ci95", "timesteps_to_reward.png",
                                    "mean timesteps until the first reward")):
        fig = Figure(figsize=(1.2 * len(rows) + 2, 4))
        ax = fig.subplots()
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
        with atomic_open(out / fname) as f:
            fig.savefig(f, format="png", dpi=120)


def plot_trajectories(results: list[Episode], policy: str, path, plant_for: Callable | None = None,
                      episodes: int = 4, radius: float = 0.35) -> None:
    """The paper's trajectory figure: camera positions on the hemisphere over the plant, a star for
    each +R_detect step, a circle otherwise; ``plant_for(plant_id)`` gives the plant to draw."""
    from matplotlib.figure import Figure

    eps = [r for r in results if r.policy == policy][:episodes]
    if not eps:
        return
    n = len(eps)
    fig = Figure(figsize=(4 * n, 4.2))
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
        th, ph = t[:, 0], t[:, 1]
        P = radius * np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], 1)
        ax.plot(P[:, 0], P[:, 1], P[:, 2], color="0.4", lw=0.8)
        hit = t[:, 3] > 0  # rewarded steps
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
    with atomic_open(path) as f:
        fig.savefig(f, format="png", dpi=110)


def summary_table(rows: list[dict]) -> str:
    """A Markdown table of the per-policy figures."""
    def pct(x):
        return "–" if x is None or not math.isfinite(float(x)) else f"{100 * float(x):.1f} %"

    return markdown_table(
        ["policy", "mean return (95 %)", "steps to first reward (95 %)", "no reward",
         "long eps: high / low / no fixation", "oracle vs truth on visited views: false / missed rewards"],
        [[r["policy"], f"{r['mean_return']:.2f} ± {r['return_ci95']:.2f}",
          f"{r['mean_steps_to_reward']:.1f} ± {r['steps_ci95']:.1f}", f"{100 * r['share_without_reward']:.0f} %",
          f"{r['fixation_high']} / {r['fixation_low']} / {r['fixation_none']} of {r['long_episodes']}",
          f"{pct(r.get('false_reward_rate'))} / {pct(r.get('missed_reward_rate'))} of {r.get('views', 0)}"]
         for r in rows])


def paired_table(rows: list[dict]) -> str:
    """A Markdown table of ``paired_first_reward`` results, one policy against each of the others."""
    a = rows[0]["a"] if rows else "policy"
    return markdown_table(
        [f"{a} vs", "plants both reward", f"{a} steps", "other's steps", "difference (95 %)",
         f"{a} faster / other faster / tie", f"only {a} / only other rewards"],
        [[r["b"], f"{r['plants_both_reward']} of {r['plants']}", f"{r['a_mean_steps']:.2f}", f"{r['b_mean_steps']:.2f}",
          f"{r['mean_difference']:+.2f} ± {r['difference_ci95']:.2f}", f"{r['a_faster']} / {r['b_faster']} / {r['ties']}",
          f"{r['only_a_rewards']} / {r['only_b_rewards']}"] for r in rows])
