"""Statistics over training seeds and plants, after rliable (Agarwal et al. 2021, "Deep RL at the Edge
of the Statistical Precipice"): ``berryrl stats``.

A *row* is one configuration (an agent's preset and every resolved training field, its oracle and
checkpoint rule; or one baseline) pooled over every ``berryrl eval`` folder of it that is given: its
scores form a (runs, plants) matrix, one run per training seed (a rerun of a seed is one more run,
pooled, never chosen between), the plants the same for every row (``report.merge_evals``'s check).
A baseline is one run. Two metrics per episode:

- ``return``: the episode's return (higher is better);
- ``steps``: the timestep of the first reward, an episode without one counting ``max_steps + 1``
  (lower is better). Unlike the paper's mean over the rewarded episodes only, every policy is
  measured on every plant.

Per row and metric: the mean and the interquartile mean (``rliable.metrics.aggregate_mean`` /
``aggregate_iqm``: the mean of the middle 50 % of all runs x plants scores), each with a 95 %
stratified-bootstrap interval: each resample draws the plants with replacement (the plants are a sample
of the plant population) and, for each drawn plant, the runs with replacement (the seeds are a sample
of the training seeds): rliable's ``StratifiedBootstrap(task_bootstrap=True)``, percentile intervals.
Between two rows (``compare``): the probability of improvement (rliable's point estimate: P(X > Y) on
a plant, ties half, averaged over the plants; for steps, X faster) and the mean paired difference
X - Y (for steps, negative is faster), each with the same bootstrap, the plants drawn once for both
rows (paired by plant, clustered: a plant's seeds move together) and the runs of each row drawn on
their own (the seed variance of both included). rliable's own interval for the probability of
improvement resamples the runs only (the plants fixed); drawing the plants too makes it wider: it
speaks of new plants, not only of new seeds. A resample whose statistic is undefined (NaN) is left
out of the interval; ``bootstrap`` says how many were.
The bootstrap here is that scheme written out with a local generator (rliable's draws from numpy's
global one) and allows rows with different numbers of runs; ``tests/test_rl_stats.py`` checks it
against ``rliable.library.get_interval_estimates``. Performance profiles are rliable's
(``create_performance_profile``, ``plot_utils.plot_performance_profiles``).
"""

from __future__ import annotations

import glob
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import RLError

__all__ = ["Row", "METRICS", "REPS", "load_row", "load_baselines", "aggregate", "compare", "bootstrap", "iqm",
           "probability_of_improvement", "config_key", "expand", "run_stats", "plot_profiles", "table"]

METRICS = {"return": 1, "steps": -1}  # +1: higher is better
REPS = 2000  # bootstrap resamples
RUN_FIELDS_NOT_CONFIG = ("seed", "out", "resume")  # a run's training fields that do not make its configuration


@dataclass
class Row:
    name: str
    policy: str
    folders: list[str]
    seeds: list
    plant_ids: list[int]
    scores: dict[str, np.ndarray] = field(default_factory=dict)  # metric -> (runs, plants)
    config: dict | None = None
    world: dict = field(default_factory=dict)  # what decided the episodes (report._world)

    @property
    def runs(self) -> int:
        return len(self.folders)


def iqm(x: np.ndarray) -> float:
    """The interquartile mean of every score of ``x`` (rliable's ``aggregate_iqm``)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(np.asarray(x, float)))


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) on a plant (ties count half), averaged over the plants: rliable's
    ``metrics.probability_of_improvement`` (there by Mann-Whitney U per plant), vectorised. ``x``:
    (runs_x, plants), ``y``: (runs_y, plants)."""
    x, y = np.asarray(x, float)[:, None, :], np.asarray(y, float)[None, :, :]
    return float(((x > y) + 0.5 * (x == y)).mean(axis=(0, 1)).mean())


def bootstrap(arrays: list[np.ndarray], func, reps: int = REPS, seed: int = 0, size: float = 0.95,
              paired_runs: bool = False):
    """(point estimate, (low, high)) of ``func(*arrays)`` with a percentile interval of ``size`` from
    ``reps`` stratified resamples (the module's docstring): the plants drawn once for all arrays, each
    array's runs drawn per drawn plant. Every array is (runs, plants) with the same plants.
    ``paired_runs``: run i of every array is the same run (one agent evaluated two ways), so the runs
    are drawn once for all arrays too."""
    arrays = [np.asarray(a, float) for a in arrays]
    plants = arrays[0].shape[1]
    if any(a.ndim != 2 or a.shape[1] != plants for a in arrays):
        raise RLError("every score matrix must be (runs, plants) over the same plants")
    if paired_runs and len({a.shape[0] for a in arrays}) != 1:
        raise RLError("paired runs need the same runs in every score matrix")
    rng = np.random.default_rng(seed)
    point = float(func(*arrays))
    stats = np.empty(reps)
    for b in range(reps):
        p = rng.integers(0, plants, plants)
        if paired_runs:
            r = rng.integers(0, arrays[0].shape[0], (arrays[0].shape[0], plants))
            res = [a[r, p[None, :]] for a in arrays]
        else:
            res = [a[rng.integers(0, a.shape[0], (a.shape[0], plants)), p[None, :]] for a in arrays]
        stats[b] = func(*res)
    ok = stats[np.isfinite(stats)]
    if ok.size < reps / 2:  # undefined in most resamples: no interval
        return point, (float("nan"), float("nan"))
    lo, hi = np.percentile(ok, [100 * (1 - size) / 2, 100 * (1 + size) / 2])
    return point, (float(lo), float(hi))


# ---------------------------------------------------------------------------------------------------
# rows from evaluation folders
# ---------------------------------------------------------------------------------------------------
def expand(patterns: list[str]) -> list[str]:
    """Folders named by ``patterns`` (each a path or a glob), in order, each once."""
    out, seen = [], set()
    for p in patterns:
        hits = sorted(glob.glob(p)) if any(c in p for c in "*?[") else [p]
        if not hits:
            raise RLError(f"no folder matches {p!r}")
        for h in hits:
            if Path(h).resolve() not in seen:
                seen.add(Path(h).resolve())
                out.append(h)
    return out


def _run_config(meta: dict, folder) -> dict | None:
    """The evaluated agent's run config.json: recorded in the meta (``agent_run``) by berryrl eval, else
    read beside the agent's path (relative to the working directory or a folder above the evaluation)."""
    if meta.get("agent_run") is not None:
        return meta["agent_run"]
    agent = meta.get("agent")
    if not agent:
        return None
    for base in (*Path(folder).resolve().parents, Path.cwd()):
        p = base / agent
        if p.is_file():
            from .protocol import run_dir_of

            try:
                return json.loads((run_dir_of(p) / "config.json").read_text())
            except (OSError, ValueError):
                return None
    return None


def config_key(meta: dict, folder) -> dict:
    """What makes an evaluated agent's configuration: its run's preset and every resolved field but the
    seed and the folder (``RUN_FIELDS_NOT_CONFIG``), and which checkpoint of the run it is."""
    cfg = _run_config(meta, folder)
    if cfg is None:
        raise RLError(f"{folder}: the agent's run config.json is not found (evaluate a checkpoint inside its run folder)")
    train = {k: v for k, v in _train_fields(cfg).items() if k not in RUN_FIELDS_NOT_CONFIG}
    from .protocol import checkpoint_kind

    ckpt = meta.get("agent_checkpoint") or checkpoint_kind(meta["agent"])
    return {"preset": cfg.get("preset"), "ddpg": cfg.get("ddpg"), "env": cfg.get("env"), "train": train,
            "checkpoint": ckpt}


def _train_fields(cfg: dict) -> dict:
    """A run config.json's training fields: its "train" (berryrl since the presets), else the top-level
    fields of an older config.json (steps, seed, parallel, actors)."""
    if cfg.get("train") is not None:
        return cfg["train"]
    return {k: v for k, v in cfg.items() if k not in ("preset", "ddpg", "env")}


def _seed_of(meta: dict, folder):
    return _train_fields(_run_config(meta, folder) or {}).get("seed")


def _run_id(meta: dict, folder):
    """What identifies the evaluated run's checkpoint: the checkpoint file's digest (``agent_sha256``), or,
    for evaluations written before it was recorded, its run folder and which checkpoint, or the path."""
    if meta.get("agent_sha256"):
        return ("sha256", meta["agent_sha256"])
    cfg = _run_config(meta, folder) or {}
    out = _train_fields(cfg).get("out")
    return (out, meta.get("agent_checkpoint")) if out else (meta.get("agent"),)


def _diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        x, y = a.get(k), b.get(k)
        if isinstance(x, dict) and isinstance(y, dict):
            out += _diff(x, y, f"{prefix}{k}.")
        elif x != y:
            out.append(f"{prefix}{k}")
    return out


def _scores(eps, max_steps: int) -> dict[str, np.ndarray]:
    return {"return": np.array([e.ret for e in eps], float),
            "steps": np.array([e.first_reward if e.first_reward > 0 else max_steps + 1 for e in eps], float)}


def _episodes(folder, policy: str):
    """(episodes of ``policy`` by plant id order, meta, world) of an eval folder."""
    from .env import PAPER_EPISODE_STEPS
    from .report import _world, read_eval

    eps, meta = read_eval(folder)
    mine = sorted((e for e in eps if e.policy == policy), key=lambda e: e.plant_id)
    if not mine:
        found = ", ".join(dict.fromkeys(e.policy for e in eps))
        raise RLError(f"{folder} has no policy {policy!r} (found: {found})")
    max_steps = int((meta.get("env") or {}).get("max_steps") or PAPER_EPISODE_STEPS)
    return mine, meta, _world(meta, folder), max_steps


def load_row(name: str, folders: list[str], policy: str = "agent") -> Row:
    """One configuration's row: ``policy`` of every folder, one run each. Refused (RLError) when the
    folders' agents are of different configurations or the folders ran different episodes."""
    if not folders:
        raise RLError(f"row {name!r} names no folder")
    row, first, runs = None, None, {}
    for f in folders:
        eps, meta, world, max_steps = _episodes(f, policy)
        key = config_key(meta, f) if policy in ("agent", "hybrid") else {"policy": policy}
        ids = [e.plant_id for e in eps]
        if row is None:
            row = Row(name, policy, [], [], ids, {m: [] for m in METRICS}, key)
            first = (f, world)
        else:
            if key != row.config:
                raise RLError(f"row {name!r} pools different configurations: {f} and {row.folders[0]} differ in "
                              f"{', '.join(_diff(key, row.config))}")
            if world != first[1] or ids != row.plant_ids:
                what = ", ".join(_diff(world, first[1])) or "plant ids"
                raise RLError(f"{f} and {first[0]} did not run the same episodes (they differ in {what})")
        if policy in ("agent", "hybrid"):
            rid = _run_id(meta, f)
            if rid in runs:
                raise RLError(f"{f} and {runs[rid]} evaluated the same checkpoint of the same run: a run counts once "
                              "(a rerun is a new training)")
            runs[rid] = f
        row.folders.append(str(f))
        row.seeds.append(_seed_of(meta, f) if policy in ("agent", "hybrid") else meta.get("seed"))
        for m, v in _scores(eps, max_steps).items():
            row.scores[m].append(v)
    order = sorted(range(len(row.folders)), key=lambda i: (row.seeds[i] is None, row.seeds[i] or 0, row.folders[i]))
    row.folders, row.seeds = [row.folders[i] for i in order], [row.seeds[i] for i in order]
    row.scores = {m: np.stack([v[i] for i in order]) for m, v in row.scores.items()}
    row.world = first[1]
    return row


def load_baselines(folder, policies: list[str] | None = None) -> list[Row]:
    """A row per baseline policy of an eval folder (one run each)."""
    from .report import read_eval
    from .stats import BASELINES

    eps, _ = read_eval(folder)
    have = list(dict.fromkeys(e.policy for e in eps))
    names = [p for p in (policies or BASELINES) if p in have]
    if not names:
        raise RLError(f"{folder} has no baseline policy (found: {', '.join(have)})")
    return [load_row(p, [folder], p) for p in names]


# ---------------------------------------------------------------------------------------------------
# statistics
# ---------------------------------------------------------------------------------------------------
def aggregate(row: Row, reps: int = REPS, seed: int = 0) -> dict:
    """Per metric: mean and IQM with their 95 % intervals over runs x plants."""
    out = {"row": row.name, "policy": row.policy, "runs": row.runs, "plants": len(row.plant_ids),
           "seeds": row.seeds}
    for m in METRICS:
        s = row.scores[m]
        mean, (mlo, mhi) = bootstrap([s], np.mean, reps, seed)
        q, (qlo, qhi) = bootstrap([s], iqm, reps, seed)
        out[m] = {"mean": mean, "mean_ci95": [mlo, mhi], "iqm": q, "iqm_ci95": [qlo, qhi]}
    return out


def compare(x: Row, y: Row, reps: int = REPS, seed: int = 0) -> dict:
    """Row ``x`` against row ``y`` on the same plants: per metric the probability that ``x`` improves on
    ``y`` and the mean paired difference x - y, each with its 95 % interval."""
    if x.plant_ids != y.plant_ids:
        raise RLError(f"rows {x.name!r} and {y.name!r} were evaluated on different plants")
    out = {"row": x.name, "versus": y.name}
    for m, sign in METRICS.items():
        a, b = x.scores[m], y.scores[m]
        poi, (plo, phi) = bootstrap([a, b], lambda u, v: probability_of_improvement(sign * u, sign * v), reps, seed)
        d, (dlo, dhi) = bootstrap([a, b], lambda u, v: u.mean() - v.mean(), reps, seed)
        out[m] = {"probability_of_improvement": poi, "poi_ci95": [plo, phi], "mean_difference": d,
                  "difference_ci95": [dlo, dhi]}
    return out


def profile_colors(n: int) -> list:
    """``n`` distinct colours for the profile curves: matplotlib's ten cycle colours (C0-C9), or tab20's
    twenty when there are more rows (the cycle would repeat C0 as the eleventh), or n points of turbo
    beyond twenty."""
    if n <= 10:
        return [f"C{i}" for i in range(n)]
    from matplotlib import colormaps

    if n <= 20:
        return [colormaps["tab20"](i) for i in range(n)]
    return [colormaps["turbo"](i / (n - 1)) for i in range(n)]


def plot_profiles(rows: list[Row], path, metric: str = "return", reps: int = 200, seed: int = 0) -> None:
    """rliable's performance profile of ``metric``: the share of runs x plants scoring above tau, with
    its bootstrap band (``reps`` resamples: a picture, not a figure), one curve per row (numpy's global generator, which rliable draws from, is seeded
    for the call and put back as it was)."""
    from matplotlib.figure import Figure
    from rliable import library as rly
    from rliable import plot_utils

    scores = {r.name: (r.scores[metric] if METRICS[metric] > 0 else -r.scores[metric]) for r in rows}
    allv = np.concatenate([v.ravel() for v in scores.values()])
    taus = np.linspace(allv.min(), allv.max(), 101)
    state = np.random.get_state()
    try:
        np.random.seed(seed)
        prof, cis = rly.create_performance_profile(scores, taus, reps=reps, task_bootstrap=True)
    finally:
        np.random.set_state(state)
    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    colors = dict(zip(scores, profile_colors(len(scores))))
    label = {"return": "episode return $\\tau$", "steps": "$-$ steps to the first reward $\\tau$"}[metric]
    plot_utils.plot_performance_profiles(prof, taus, performance_profile_cis=cis, colors=colors, ax=ax,
                                         xlabel=label, ylabel="share of runs x plants above $\\tau$")
    from matplotlib.lines import Line2D

    ax.legend([Line2D([0], [0], color=colors[n]) for n in scores], list(scores), loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def run_stats(rows: list[Row], out, reps: int = REPS, seed: int = 0, versus: list[str] | None = None) -> dict:
    """``berryrl stats``: every row's aggregates and every agent row against each row of ``versus``
    (default: every baseline row, and the best baseline by mean return), written to ``out``:
    stats.csv, improvement.csv, stats.json (written last), profile_return.png, profile_steps.png."""
    import csv

    from berrydata.atomic import atomic_open, atomic_write_text

    from .stats import BASELINES

    if not rows:
        raise RLError("no rows to compare")
    names = [r.name for r in rows]
    if len(set(names)) != len(names):
        raise RLError(f"row names must differ, got {', '.join(names)}")
    first = rows[0]
    for r in rows[1:]:
        if r.world != first.world or r.plant_ids != first.plant_ids:
            what = ", ".join(_diff(r.world, first.world)) or "plant ids"
            raise RLError(f"rows {r.name!r} and {first.name!r} did not run the same episodes (they differ in {what})")
    aggs = [aggregate(r, reps, seed) for r in rows]
    base = [r for r in rows if r.policy in BASELINES]
    agents = [r for r in rows if r.policy not in BASELINES]
    by = {r.name: r for r in rows}
    if versus:
        bad = [v for v in versus if v not in by]
        if bad:
            raise RLError(f"--versus {bad[0]!r} is no row (rows: {', '.join(names)})")
        against = [by[v] for v in versus]
    else:
        against = list(base)
    best = max(base, key=lambda r: r.scores["return"].mean()) if base else None
    comps = [dict(compare(a, b, reps, seed), best_baseline=b is best) for a in agents for b in against if a is not b]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(out / "stats.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "policy", "runs", "plants", "metric", "mean", "mean_lo", "mean_hi", "iqm", "iqm_lo", "iqm_hi"])
        for a in aggs:
            for m in METRICS:
                s = a[m]
                w.writerow([a["row"], a["policy"], a["runs"], a["plants"], m, *(f"{v:.4f}" for v in (
                    s["mean"], *s["mean_ci95"], s["iqm"], *s["iqm_ci95"]))])
    with atomic_open(out / "improvement.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "versus", "best_baseline", "metric", "probability_of_improvement", "poi_lo", "poi_hi",
                    "mean_difference", "difference_lo", "difference_hi"])
        for c in comps:
            for m in METRICS:
                s = c[m]
                w.writerow([c["row"], c["versus"], c["best_baseline"], m, *(f"{v:.4f}" for v in (
                    s["probability_of_improvement"], *s["poi_ci95"], s["mean_difference"], *s["difference_ci95"]))])
    for m in METRICS:
        plot_profiles(rows, out / f"profile_{m}.png", m, seed=seed)
    result = {"interval": "95 % stratified bootstrap over runs (training seeds) x plants, percentile", "reps": reps,
              "seed": seed, "plants": first.plant_ids and [first.plant_ids[0], first.plant_ids[-1]],
              "world": first.world, "best_baseline": best.name if best else None,
              "rows": [dict(a, folders=r.folders) for a, r in zip(aggs, rows)], "comparisons": comps}
    atomic_write_text(out / "stats.json", json.dumps(result, indent=2, default=_json_default))
    return result


def _json_default(x):
    if isinstance(x, (np.integer, np.floating)):
        return x.item()
    raise TypeError(type(x).__name__)


def table(result: dict) -> str:
    """The rows and the comparisons as markdown: mean [95 % interval] and IQM [interval]."""
    from .report import markdown_table

    def ci(v, lo_hi, nd=2):
        if not math.isfinite(v):
            return "–"
        if not all(math.isfinite(x) for x in lo_hi):
            return f"{v:.{nd}f} [–]"
        return f"{v:.{nd}f} [{lo_hi[0]:.{nd}f}, {lo_hi[1]:.{nd}f}]"

    rows = [[a["row"], a["runs"], a["plants"], ci(a["return"]["mean"], a["return"]["mean_ci95"]),
             ci(a["return"]["iqm"], a["return"]["iqm_ci95"]), ci(a["steps"]["mean"], a["steps"]["mean_ci95"], 1),
             ci(a["steps"]["iqm"], a["steps"]["iqm_ci95"], 1)] for a in result["rows"]]
    lines = [markdown_table(["row", "runs", "plants", "return: mean", "return: IQM", "steps: mean", "steps: IQM"], rows)]
    if result["comparisons"]:
        comp = [[c["row"], c["versus"] + (" (best)" if c["best_baseline"] else ""),
                 ci(c["return"]["probability_of_improvement"], c["return"]["poi_ci95"]),
                 ci(c["return"]["mean_difference"], c["return"]["difference_ci95"]),
                 ci(c["steps"]["probability_of_improvement"], c["steps"]["poi_ci95"]),
                 ci(c["steps"]["mean_difference"], c["steps"]["difference_ci95"], 1)] for c in result["comparisons"]]
        lines += ["", markdown_table(["row", "versus", "return: P(improvement)", "return: difference",
                                      "steps: P(faster)", "steps: difference (< 0: faster)"], comp)]
    lines += ["", f"[lo, hi]: {result['interval']}, {result['reps']} resamples."]
    return "\n".join(lines)
