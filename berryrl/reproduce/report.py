"""``berryrl reproduce``'s report: ``OUT/REPORT.md`` (the paper's figures beside ours, each row naming
its command and files), its figures in ``OUT/figures/`` and ``OUT/report.json``, from the stages' files.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

from berrydata.atomic import atomic_write_json, atomic_write_text

from ..errors import RLError
from ..report import markdown_table, policy_rows
from .plan import command_line, plan
from .scales import PAPER_FIGURES, REPORT_FORMAT, STAGES, Scale, agent_dir, cost_seeds, eval_dir

__all__ = ["write_report"]


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise RLError(f"the report needs {path}, which is missing or unreadable ({e}): run the earlier stages") from None


_ROW_KEYS = ("episodes", "mean_return", "return_ci95", "mean_steps_to_reward", "steps_ci95", "episodes_without_reward",
             "share_without_reward", "mean_length", "share_terminated", "long_episodes", "fixation_high",
             "fixation_low", "fixation_none", "views", "views_both_reward", "views_false_reward", "views_missed_reward",
             "false_reward_rate", "missed_reward_rate")


def _rows(folder: Path, want=("agent", "hybrid"), missing: list | None = None) -> dict[str, dict]:
    """The per-policy rows of an evaluation folder; one not evaluated yet (no results.json) gives rows of
    NaN for ``want`` and is listed in ``missing`` (the report of a run still in progress says so)."""
    if missing is not None and not (folder / "results.json").exists():
        missing.append(folder.relative_to(folder.parent.parent).as_posix())
        return {p: {"policy": p, **{k: float("nan") for k in _ROW_KEYS}} for p in want}
    return policy_rows(folder)


def _fmt(x, nd=2, pct=False) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{100 * x:.1f} %" if pct else f"{x:.{nd}f}"


def _pm(r: dict, key: str, ci: str, nd=2) -> str:
    return f"{_fmt(r[key], nd)} ± {_fmt(r[ci], nd)}" if r else "–"


def _minutes(out: Path, stage: str) -> float | None:
    p = out / "stages" / f"{stage}.json"
    return json.loads(p.read_text())["minutes"] if p.exists() else None


def _fix(r: dict) -> str:
    return " / ".join(_fmt(r[k], 0) for k in ("fixation_high", "fixation_low", "fixation_none")) + \
        f" of {_fmt(r['long_episodes'], 0)}"


def _paired(heads: dict) -> str:
    p = heads.get("agent_vs_fastest_baseline_on_plants_both_reward")
    if not p:
        return "–"
    return (f"{_fmt(p['a_mean_steps'])} vs {_fmt(p['b_mean_steps'])} on {p['plants_both_reward']} plants "
            f"({_fmt(p['mean_difference'], 2)} ± {_fmt(p['difference_ci95'], 2)})")


def _seed_folders(out: Path, spec, oracle: str) -> list[str]:
    """Every evaluation of ``spec`` with ``oracle`` in the folder (each seed's, the scale's and any other),
    by seed: the seeds a row pools."""
    import re

    found = []
    for f in (out / "eval").glob(f"{spec.name}-s*-{oracle}"):
        m = re.fullmatch(rf"{re.escape(spec.name)}-s(\d+)-{oracle}", f.name)
        if m and (f / "results.json").exists():
            found.append((int(m.group(1)), str(f)))
    return [f for _, f in sorted(found)]


def _pooled_stats(out: Path, scale: Scale, base_det: str) -> dict | None:
    """``berryrl stats`` of the baselines and of every agent row over every seed found (``rlstats``), in
    ``out/stats``; and the truth-trained agent's loss with the detector, seeds paired. None before the
    baselines and a first agent are evaluated. A row whose folders are of different configurations is
    refused (RLError)."""
    from .. import rlstats

    if not (out / base_det / "results.json").exists():
        return None
    rows = rlstats.load_baselines(out / base_det)
    n_base, seeds = len(rows), []
    for spec in scale.agents:
        folders = _seed_folders(out, spec, "detector")
        if not folders:
            continue
        for pol in ("agent", "hybrid"):
            have = [f for f in folders if pol in policy_rows(f)]
            if have:
                rows.append(rlstats.load_row(f"{spec.name} {pol}", have, pol))
        seeds.append(f"{spec.name}: {len(folders)}")
    if len(rows) == n_base:
        return None
    result = rlstats.run_stats(rows, out / "stats")
    pooled = {"stats": result, "seeds_text": ", ".join(seeds)}
    truth = next((s for s in scale.agents if s.role == "truth"), None)
    if truth is not None:
        t_t, t_d = _seed_folders(out, truth, "truth"), _seed_folders(out, truth, "detector")
        def run_name(f):  # eval/NAME-sK-ORACLE -> NAME-sK
            return Path(f).name.rsplit("-", 1)[0]

        by_run = {run_name(f): f for f in t_t}
        pairs = [(by_run[run_name(f)], f) for f in t_d if run_name(f) in by_run]
        if pairs:
            a = rlstats.load_row("truth-evaluated", [p[0] for p in pairs])
            b = rlstats.load_row("detector-evaluated", [p[1] for p in pairs])
            if a.plant_ids == b.plant_ids:
                lost, ci = rlstats.bootstrap([b.scores["return"], a.scores["return"]],
                                             lambda d, t: 1.0 - d.mean() / t.mean() if t.mean() > 0 else float("nan"),
                                             paired_runs=True)
                pooled["cost"] = {"runs": len(pairs), "lost": lost, "lost_ci95": list(ci),
                                  "folders": [list(p) for p in pairs]}
    return pooled


def write_report(out: Path, scale: Scale) -> dict:
    """REPORT.md, figures/ and report.json from the stages' files in ``out``; every number read from a
    file the stages wrote, each table row naming its command and files."""
    import numpy as np

    from .. import report as rep
    from .. import rlstats, stats

    out = Path(out)
    cmds = plan(scale)
    numbered = [c for st in STAGES[:-1] for c in cmds[st]]
    cid = {c[c.index("--out") + 1]: i + 1 for i, c in enumerate(numbered) if "--out" in c}
    made = {c[c.index("--out") + 1]: ("metrics.json" if c[:2] == ["berrydet", "eval"] else "results.json")
            for c in numbered if "--out" in c}
    det_m = _read_json(out / "detector/eval/metrics.json")
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    shutil.copyfile(out / "detector/eval/pr_curve.png", figs / "pr_curve_ripe.png")

    def src(*folders: str) -> str:
        """The files a row is read from, each with the number of the command that wrote it (listed at the end)."""
        return ", ".join(f"`{f}/{made[f]}` ([{cid[f]}](#every-command))" for f in folders)

    base_det = eval_dir("baselines", "detector")
    missing: list[str] = []
    bdet = _rows(out / base_det, stats.BASELINES, missing)
    specs = {s.role: s for s in scale.agents}
    head, paper, truth = specs["headline"], specs["paper"], specs["truth"]

    def agent_eval(spec, seed, oracle):
        return eval_dir(Path(agent_dir(spec, seed)).name, oracle)

    # the paper's evaluation, detector oracle: baselines, the paper's agent, our agent (seed 0) and hybrids
    pe, he = agent_eval(paper, paper.seeds[0], "detector"), agent_eval(head, head.seeds[0], "detector")
    prow, hrow = _rows(out / pe, missing=missing), _rows(out / he, missing=missing)
    table = [dict(bdet[n], policy=n) for n in bdet]
    table += [dict(prow["agent"], policy="agent (paper)"), dict(prow["hybrid"], policy="hybrid (paper)"),
              dict(hrow["agent"], policy="agent"), dict(hrow["hybrid"], policy="hybrid")]
    # the bar charts: baselines, our agent and its hybrid (the names the charts colour)
    rep.plot_bars([bdet[n] for n in bdet] + [hrow["agent"], hrow["hybrid"]], figs)
    for p in ("trajectories_agent.png", "trajectories_hybrid.png"):
        if (out / he / p).exists():
            shutil.copyfile(out / he / p, figs / p)
    # headline comparisons against the baselines, on the same plants
    def head_of(rows, folder):
        if base_det in missing or folder in missing:
            return {}
        return stats.headline([bdet[n] for n in bdet] + [rows["agent"], rows["hybrid"]],
                              rep.merge_evals([out / base_det, out / folder]))

    heads, pheads = head_of(hrow, he), head_of(prow, pe)

    def seed_rows(spec):
        """The detector-oracle evaluation of each seed of ``spec`` (the hybrid: the first seed's)."""
        rows = []
        for s in spec.seeds:
            r = _rows(out / agent_eval(spec, s, "detector"), missing=missing)
            hy = r.get("hybrid", {})
            rows.append({"seed": s, "agent_return": r["agent"]["mean_return"],
                         "agent_steps": r["agent"]["mean_steps_to_reward"],
                         "agent_no_reward": r["agent"]["share_without_reward"],
                         "hybrid_return": hy.get("mean_return", float("nan")),
                         "hybrid_steps": hy.get("mean_steps_to_reward", float("nan")),
                         "folder": agent_eval(spec, s, "detector")})
        return rows

    def spread(rows, key):
        """Mean and sample standard deviation over the seeds' ``key``."""
        v = np.array([x[key] for x in rows], float)
        v = v[np.isfinite(v)]
        return (float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else float("nan")) if v.size else (float("nan"),) * 2

    seeds, paper_seeds = seed_rows(head), seed_rows(paper)
    if len(paper.seeds) > 1:
        m, sd = spread(paper_seeds, "agent_return")
        paper_over_seeds = f"; over seeds {', '.join(map(str, paper.seeds))}: {_fmt(m)} ± {_fmt(sd)} (mean ± sd)"
    else:
        paper_over_seeds = ""

    # the cost table: trained with truth / with the detector x evaluated with truth / with the detector, for
    # each seed the two recipes share (the hybrid of each recipe's first seed only)
    shared = cost_seeds(scale)
    cost = []
    for seed in shared:
        for spec, trained in ((head, "detector"), (truth, "truth")):
            for oracle in ("truth", "detector"):
                f = agent_eval(spec, seed, oracle)
                pols = ("agent", "hybrid") if seed == spec.seeds[0] else ("agent",)
                r = _rows(out / f, want=pols, missing=missing)
                for pol in pols:
                    cost.append({"policy": pol, "trained": trained, "evaluated": oracle, "seed": seed, **{
                        k: r[pol][k] for k in ("mean_return", "return_ci95", "mean_steps_to_reward", "steps_ci95",
                                               "share_without_reward", "false_reward_rate", "missed_reward_rate",
                                               "views")},
                        "folder": f})

    def cell(trained, oracle, seed, pol="agent"):
        return next(c for c in cost if (c["trained"], c["evaluated"], c["seed"], c["policy"]) == (trained, oracle, seed, pol))

    # the share of its truth-evaluated return the truth-trained agent loses with the detector: by seed, and
    # pooled over the seeds (of a positive return only: a negative one has nothing to lose)
    def lost(t_t, t_d):
        return 1.0 - t_d / t_t if t_t > 0 else float("nan")

    t_t = [cell("truth", "truth", s)["mean_return"] for s in shared]
    t_d = [cell("truth", "detector", s)["mean_return"] for s in shared]
    loss_by_seed = [lost(a, b) for a, b in zip(t_t, t_d)]
    loss = lost(float(np.mean(t_t)), float(np.mean(t_d)))
    cost_folders = [agent_eval(truth, s, o) for s in shared for o in ("truth", "detector")]
    missing = sorted(set(missing))
    pooled = _pooled_stats(out, scale, base_det)

    # the paper's figures beside ours
    op = det_m["operating_point"]
    ripe = det_m.get("per_class", {}).get("ripe", {})
    best_ret = heads.get("best_baseline_return", {})
    paper_rows = [
        ("detector: ripe precision / recall at confidence 0.6, IoU 0.5", "0.9 / < 0.2 (PR figure)",
         f"{_fmt(op['precision'], 3)} / {_fmt(op['recall'], 3)}", src("detector/eval")),
        ("detector: AP50 ripe / all, AP", "–", f"{_fmt(ripe.get('AP50'), 3)} / {_fmt(det_m['AP50'], 3)}, "
         f"{_fmt(det_m['AP'], 3)}", src("detector/eval")),
        ("agent return / random's (the paper's agent)", f"{PAPER_FIGURES['agent_return_over_random']}x",
         f"{_fmt(pheads.get('agent_return_over_random'), 1)}x", src(base_det, pe)),
        ("agent return / random's (our agent)", f"{PAPER_FIGURES['agent_return_over_random']}x",
         f"{_fmt(heads.get('agent_return_over_random'), 1)}x", src(base_det, he)),
        ("the paper's agent vs the best baseline on return", "on par",
         f"{_fmt(prow['agent']['mean_return'])} vs {best_ret.get('policy', '–')} {_fmt(best_ret.get('return'))}"
         + paper_over_seeds, src(base_det, pe, *[x["folder"] for x in paper_seeds[1:]])),
        ("hybrid return / agent's (the paper's agent)", f"{PAPER_FIGURES['hybrid_return_over_agent']}x",
         f"{_fmt(prow['hybrid']['mean_return'] / prow['agent']['mean_return'] if prow['agent']['mean_return'] else float('nan'), 2)}x",
         src(pe)),
        ("the paper's agent faster to the first reward than the best baseline",
         f"{100 * PAPER_FIGURES['agent_faster_than_best_baseline']:.1f} %",
         f"{_fmt(pheads.get('agent_faster_than_best_baseline'), pct=True)} "
         f"(vs {pheads.get('best_baseline_steps', {}).get('policy', '–')})", src(base_det, pe)),
        ("our agent faster to the first reward than the best baseline",
         f"{100 * PAPER_FIGURES['agent_faster_than_best_baseline']:.1f} %",
         f"{_fmt(heads.get('agent_faster_than_best_baseline'), pct=True)} "
         f"(vs {heads.get('best_baseline_steps', {}).get('policy', '–')})", src(base_det, he)),
        ("our agent against that baseline on the plants both reward (steps, mean difference, 95 %)", "–",
         _paired(heads), src(base_det, he)),
        ("hybrid above every baseline on return", "yes (by far)",
         "yes" if heads.get("hybrid_beats_every_baseline_on_return") else "no", src(base_det, he)),
        ("fixation of the paper's agent, long episodes: high / low / none",
         "{high} / {low} / {none} of {long_episodes}".format(**PAPER_FIGURES["fixation"]),
         _fix(prow["agent"]), src(pe)),
        ("fixation of our agent, long episodes: high / low / none",
         "{high} / {low} / {none} of {long_episodes}".format(**PAPER_FIGURES["fixation"]),
         _fix(hrow["agent"]), src(he)),
        ("truth-trained agent's return lost when the detector rewards it" + (f" ({len(shared)} seeds)" if len(shared) > 1 else ""),
         "–", _fmt(loss, pct=True), src(*cost_folders)),
    ]

    L = [f"# berry reproduces Sather & Zhang: `berryrl reproduce --scale {scale.name}`", "",
         f"Scale **{scale.name}**: {scale.budget}. Every number below is read from a file in this folder; each "
         "row names the command (run in this folder; `berrydata`, `berrydet` and `berryrl` are the three CLIs) "
         "and the folder it came from. Stage times:",
         ", ".join(f"{s} {_fmt(_minutes(out, s), 1)} min" for s in STAGES[:-1]) + ".", ""]
    if missing:
        L += [f"**Not evaluated yet** (their rows read –): {', '.join(f'`{m}`' for m in missing)}. Run "
              f"`berryrl reproduce --out . --scale {scale.name}` again to finish.", ""]
    L += [
         "## The paper's figures beside ours", "",
         markdown_table(["figure", "the paper", "ours", "from"], paper_rows)]
    L += ["", "## The detector", "", "![ripe PR curves](figures/pr_curve_ripe.png)", "",
          f"`berrydet train {' '.join(scale.detector_args())}` (the config {scale.detector.config}: "
          f"{scale.detector.model} x{scale.detector.width:g}, {scale.detector.epochs} epochs"
          + (f"; run at {scale.oracle_size} px as the oracle" if scale.oracle_size else "") + "). "
          f"{det_m['images']} test images: AP {_fmt(det_m['AP'], 3)}, AP50 {_fmt(det_m['AP50'], 3)}, AP75 "
          f"{_fmt(det_m['AP75'], 3)}; ripe AP50 {_fmt(ripe.get('AP50'), 3)}; at the reward's operating point "
          f"(confidence 0.6, IoU 0.5) ripe precision {_fmt(op['precision'], 3)}, recall {_fmt(op['recall'], 3)}. "
          f"From {src('detector/eval')}.", ""]
    L += ["## The paper's evaluation (detector oracle)", "",
          f"{scale.episodes} evaluation plants, the same for every policy. From {src(base_det, pe, he)}.", "",
          rep.summary_table(table), "",
          "![mean return](figures/avg_return.png) ![timesteps to the first reward](figures/timesteps_to_reward.png)", ""]
    if (figs / "trajectories_agent.png").exists():
        L += ["![our agent's trajectories](figures/trajectories_agent.png)", ""]
    for title, spec, rows in (("our agent", head, seeds), ("the paper's agent", paper, paper_seeds)):
        if len(rows) < 2 and spec is paper:
            continue  # one seed: its figures are the tables' above
        cells = [[x["seed"], _fmt(x["agent_return"]), _fmt(x["agent_steps"]), _fmt(x["hybrid_return"]),
                  _fmt(x["hybrid_steps"]), src(x["folder"])] for x in rows]
        for key, what in (("agent_return", "agent return"), ("agent_steps", "agent steps")):
            m, sd = spread(rows, key)
            cells.append([f"mean ± sd over {len(rows)} seeds: {what}", f"{_fmt(m)} ± {_fmt(sd)}", "", "", "", ""])
        L += [f"## Seeds of {title} ({spec.label})", "",
              markdown_table(["seed", "agent return", "agent steps to first reward", "hybrid return", "hybrid steps",
                              "from"], cells), ""]
    if pooled:
        L += ["## Every seed pooled: intervals from rliable", "",
              f"Each agent row pools every training seed evaluated in this folder ({pooled['seeds_text']}), "
              f"each run on the same {scale.episodes} {scale.plants} plants with the detector as the oracle; a "
              "baseline is one run. Return and steps to the first reward (an episode without one counts "
              "max_steps + 1, so every policy is measured on every plant): mean and interquartile mean, and "
              "against each baseline the probability of improvement and the mean paired difference; each "
              "[low, high] is a 95 % stratified-bootstrap interval over seeds × plants (`berryrl stats`, "
              f"its files in `stats/`). The checkpoint of every run: {scale.checkpoint_file()} (the protocol's rule).",
              "", rlstats.table(pooled["stats"]), "", "![performance profiles](stats/profile_return.png)", ""]
        if pooled.get("cost"):
            c = pooled["cost"]
            L += [f"The truth-trained agent ({c['runs']} seeds) loses {_fmt(c['lost'], pct=True)} "
                  f"[{_fmt(c['lost_ci95'][0], pct=True)}, {_fmt(c['lost_ci95'][1], pct=True)}] of its truth-evaluated "
                  "return when the detector rewards it (95 % stratified-bootstrap interval, the seeds paired).", ""]
    L += ["## What the detector's errors cost the agent", "",
          "The default preset trained with the truth oracle or with the detector, each evaluated with either (seed"
          f"{'s' if len(shared) > 1 else ''} {', '.join(map(str, shared))}, the same {scale.episodes} plants); "
          "beside it, the detector's verdicts against the "
          "truth's on every view those evaluations visited: false rewards (rewarded views the truth would "
          "not reward, 1 − precision) and missed rewards (views the truth rewards that the detector does not, "
          "1 − recall).", ""]
    cells = []
    for c in cost:
        orc = (f"{_fmt(c['false_reward_rate'], pct=True)} / {_fmt(c['missed_reward_rate'], pct=True)} of {c['views']}"
               if c["evaluated"] == "detector" else "–")
        cells.append([c["policy"], c["seed"], c["trained"], c["evaluated"], _pm(c, "mean_return", "return_ci95"),
                      _pm(c, "mean_steps_to_reward", "steps_ci95"), _fmt(c["share_without_reward"], pct=True), orc,
                      src(c["folder"])])
    L.append(markdown_table(["policy", "seed", "trained with", "evaluated with", "mean return (95 %)",
                             "steps to first reward (95 %)", "no reward", "false / missed rewards on visited views",
                             "from"], cells))
    by_seed = (f" (pooled over seeds {', '.join(map(str, shared))}; by seed: "
               + ", ".join(_fmt(x, pct=True) for x in loss_by_seed) + ")") if len(shared) > 1 else ""
    L += ["", f"The truth-trained agent loses {_fmt(loss, pct=True)} of its truth-evaluated return when the "
          f"detector rewards it{by_seed}.", ""]
    L += ["## Every command", "", "Run in this folder, in this order, by stage (`OUT/logs/STAGE.log` has their output):", ""]
    k = 0
    for st in STAGES[:-1]:
        L += [f"**{st}**", ""]
        for c in cmds[st]:
            k += 1
            L.append(f"{k}. `{command_line(c)}`")
        L.append("")
    text = "\n".join(L)
    atomic_write_text(out / "REPORT.md", text)
    data = {"format": REPORT_FORMAT, "scale": scale.name, "not_evaluated": missing, "paper_rows": paper_rows,
            "pooled": pooled and {"stats": pooled["stats"], "cost": pooled.get("cost")}, "detector": {
        k: det_m[k] for k in ("AP", "AP50", "AP75", "per_class", "operating_point")}, "evaluation": table,
        "headline": heads, "paper_agent_headline": pheads, "seeds": seeds, "paper_seeds": paper_seeds, "cost": cost,
        "truth_agent_return_lost_with_detector": loss, "truth_agent_return_lost_by_seed": [
            {"seed": a, "lost": b} for a, b in zip(shared, loss_by_seed)]}
    atomic_write_json(out / "report.json", data, indent=2)
    return data
