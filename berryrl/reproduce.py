"""``berryrl reproduce``: the paper's loop end to end, in resumable stages, and its report.

Stages, each a list of the real commands (``python -m berrydata|berrydet|berryrl ...``, run as
subprocesses, their output in ``OUT/logs/``), each finished stage marked in ``OUT/stages/NAME.json``
with the settings it ran with:

1. ``dataset``: ``berrydata collect`` of the paper's recipe (Algorithm 1; the embedded recipe "paper").
2. ``detector``: ``berrydet train`` on it, ``berrydet eval`` on its test split (the PR curves).
3. ``agents``: ``berryrl train`` of every agent of the scale (the paper's agent: image and pose only,
   rewarded by the detector; our recipe, rewarded by the detector, over several seeds; the same
   recipe rewarded by the truth oracle, for the cost of the detector's errors).
4. ``evaluations``: ``berryrl eval`` of the baselines and of every agent (with its hybrid; the agent
   alone for an agent's other seeds) on the same evaluation plants with the detector as the oracle,
   and of our recipe's two agents with the truth oracle too (the cost table, for every seed the two
   recipes share: ``cost_seeds``).
5. ``report``: ``OUT/REPORT.md``, its figures in ``OUT/figures/``, and ``OUT/report.json``.

Rerunning skips the stages marked finished (and writes the report afresh). In a stage that was killed,
the commands that had finished (``OUT/stages/NAME.partial.json``) are skipped and the one that was
killed continues from what it wrote: collection resumes, training runs ``--resume`` from its last
checkpoint, an evaluation runs again. A folder made at another scale or with other settings is
refused, in one line.

Scales (``SCALES``): ``smoke`` (minutes: every stage and every row of the report, at toy sizes),
``cpu`` (the paper's dataset and detector, the paper's agent in 25 minutes, four 8-minute agents of
our recipe and every evaluation on 100 plants, on two cores) and ``full`` (the paper's scale: 10 000
episodes of training, 800 px observations; a GPU).
"""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from berrydata.atomic import atomic_write_json, atomic_write_text

from .errors import RLError

__all__ = ["AgentSpec", "Scale", "SCALES", "STAGES", "reproduce", "plan", "cost_seeds", "REPORT_FORMAT"]

STAGES = ("dataset", "detector", "agents", "evaluations", "report")
REPORT_FORMAT = "berryrl-reproduce-1"


@dataclass(frozen=True)
class AgentSpec:
    """One agent of a scale: trained with ``oracle`` ("detector" or "truth") and ``berryrl train`` options
    ``args``, once per seed; ``role`` says what the report does with it: "paper" (the paper's agent),
    "headline" (our recipe with the detector reward, over the seeds), "truth" (the same recipe with the
    truth oracle, for the cost table)."""

    name: str
    role: str
    oracle: str
    args: tuple[str, ...]
    seeds: tuple[int, ...] = (0,)
    label: str = ""


@dataclass(frozen=True)
class Scale:
    name: str
    collect: tuple[str, ...]  # berrydata collect options (with the recipe "paper")
    detector: tuple[str, ...]  # berrydet train options
    oracle_size: int | None  # the detector's input side inside the environment (None: its training size)
    agents: tuple[AgentSpec, ...]
    episodes: int  # evaluation plants, the same for every policy
    eval_args: tuple[str, ...] = ()  # more berryrl eval options (the smoke scale shortens its episodes)
    workers: int | None = None  # evaluation processes (None: the usable cores)
    budget: str = ""  # what it is sized for, in words
    notes: tuple[str, ...] = field(default_factory=tuple)


def _recipe(obs: int) -> tuple[str, ...]:
    """Our recipe's options: the modern preset, the oracle's confidence in the observation."""
    return ("--preset", "modern", "--image-size", str(obs), "--observe-confidence")


_SMOKE_TRAIN = ("--steps", "32", "--warmup", "16", "--batch", "8", "--max-steps", "8", "--checkpoint-every", "32",
                "--validate-episodes", "1", "--serial")

def _cpu_train(minutes: int) -> tuple[str, ...]:
    """The cpu scale's training options for a ``minutes`` budget (the paper preset's 10k random warm-up
    steps would fill an 8-minute budget: 2k, as the modern preset's)."""
    return ("--steps", "400000", "--warmup", "2000", "--validate-episodes", "6", "--checkpoint-every", "2500",
            "--max-minutes", str(minutes))


_CPU_TRAIN = _cpu_train(8)
# The paper's agent in the cpu scale: the paper's observation and reward, the modern preset (DDPG's
# settings: at 8 minutes it scores 40.23 against the paper preset's 12.23) and 25 minutes: a 30-minute
# run of it had its best checkpoint at 25 000 steps, about 24 minutes in
# (docs/experiments/2026-12-17-paper-agent-8min.md, docs/experiments/2026-12-17-reproduce-cpu-paper-30min.md).
_CPU_PAPER_TRAIN = _cpu_train(25)


def _agents(paper_obs: int, ours_obs: int, train: tuple[str, ...], paper_label: str,
            truth_seeds: tuple[int, ...] = (0,), paper_preset: str = "paper",
            paper_train: tuple[str, ...] | None = None, paper_seeds: tuple[int, ...] = (0,)) -> tuple[AgentSpec, ...]:
    """A scale's three agents: the paper's (``paper_preset`` with ``paper_train``, by default ``train``,
    over ``paper_seeds``), our recipe over three seeds, our recipe with the truth oracle (over
    ``truth_seeds``: the cost table has a row for each seed the two recipes share)."""
    paper_args = ("--preset", paper_preset, "--image-size", str(paper_obs)) + (paper_train or train)
    return (
        AgentSpec("paper", "paper", "detector", paper_args, paper_seeds, label=paper_label),
        AgentSpec("ours", "headline", "detector", _recipe(ours_obs) + train, (0, 1, 2),
                  label="our recipe (modern + confidence)"),
        AgentSpec("ours-truth", "truth", "truth", _recipe(ours_obs) + train, truth_seeds,
                  label="our recipe, trained with the truth oracle"),
    )


def cost_seeds(scale: "Scale") -> tuple[int, ...]:
    """The seeds of the cost table: those both the headline recipe and its truth-trained twin have."""
    roles = {s.role: s for s in scale.agents}
    return tuple(s for s in roles["headline"].seeds if s in roles["truth"].seeds)


_FULL_TRAIN = ("--steps", "1000000", "--validate-episodes", "20", "--checkpoint-every", "20000")

SCALES: dict[str, Scale] = {
    "smoke": Scale(
        name="smoke",
        collect=("--plants", "6", "--views", "4", "--image-size", "128"),
        detector=("--model", "yolov2-tiny", "--width", "0.25", "--img", "64", "--epochs", "1", "--batch", "8",
                  "--workers", "0"),
        oracle_size=None,
        agents=_agents(24, 24, _SMOKE_TRAIN, "the paper's agent (image + pose)", truth_seeds=(0, 1),
                       paper_seeds=(0, 1)),
        episodes=2, eval_args=("--max-steps", "6", "--trajectories", "1"), workers=1,
        budget="every stage and every row of the report in a few minutes on 2 cores (the numbers mean nothing)"),
    "cpu": Scale(
        name="cpu",
        collect=(),
        detector=("--model", "yolov2-tiny", "--width", "0.5", "--img", "416", "--epochs", "6"),
        oracle_size=320,
        agents=_agents(64, 64, _CPU_TRAIN, "the paper's agent (64 px image + pose, modern preset, 25 min)",
                       paper_preset="modern", paper_train=_CPU_PAPER_TRAIN),
        episodes=100,
        budget="2 CPU cores: the paper's dataset and detector, the paper's agent (25 min), four 8-minute agents "
               "of our recipe, every evaluation on 100 plants"),
    "full": Scale(
        name="full",
        collect=(),
        detector=("--model", "yolov2", "--img", "416", "--epochs", "30"),
        oracle_size=None,
        agents=_agents(800, 128, _FULL_TRAIN, "the paper's agent (800 px image + pose, 10 000 episodes)",
                       truth_seeds=(0, 1, 2), paper_seeds=(0, 1, 2)),
        episodes=100,
        budget="the paper's scale (10 000 training episodes, 800 px observations): a GPU machine, days"),
}

# The paper's figures (Sather & Zhang), each beside ours in the report.
PAPER_FIGURES = {
    "agent_return_over_random": 8.7,
    "hybrid_return_over_agent": 2.5,
    "agent_faster_than_best_baseline": 0.088,
    "fixation": {"high": 82, "low": 64, "none": 67, "long_episodes": 213},
}


# ---------------------------------------------------------------------------------------------------
# the plan: every command of every stage
# ---------------------------------------------------------------------------------------------------
def _cmd(tool: str, *args) -> list[str]:
    return [tool, *[str(a) for a in args]]


def _agent_dir(spec: AgentSpec, seed: int) -> str:
    return f"agents/{spec.name}-s{seed}"


def _eval_dir(what: str, oracle: str) -> str:
    return f"eval/{what}-{oracle}"


def _render_size(scale: Scale) -> int:
    """Every evaluation renders at the detector's input size in the environment, truth ones too, so the
    two oracles judge the same frames."""
    if scale.oracle_size:
        return scale.oracle_size
    args = list(scale.detector)
    return int(args[args.index("--img") + 1]) if "--img" in args else 416


def plan(scale: Scale) -> dict[str, list[list[str]]]:
    """The commands of every stage, paths relative to the output folder (``berrydata``, ``berrydet`` and
    ``berryrl`` are each ``python -m`` that package)."""
    det = "detector/best.pt"
    osz = ("--oracle-size", scale.oracle_size) if scale.oracle_size else ()
    size = _render_size(scale)
    stages = {
        "dataset": [_cmd("berrydata", "collect", "--recipe", "paper", "--out", "dataset", *scale.collect, "--quiet")],
        "detector": [_cmd("berrydet", "train", "dataset", "--out", "detector", *scale.detector, "--quiet"),
                     _cmd("berrydet", "eval", det, "dataset", "--split", "test", "--out", "detector/eval")],
        "agents": [],
        "evaluations": [],
    }
    workers = ("--workers", scale.workers) if scale.workers else ()
    common = ("--episodes", scale.episodes, "--render-size", size, *scale.eval_args, *workers, "--quiet")
    stages["evaluations"].append(
        _cmd("berryrl", "eval", "--detector", det, *osz, *common, "--out", _eval_dir("baselines", "detector")))
    # evaluations in the order the report needs them most: each recipe's first seed with the detector, the
    # truth-oracle evaluations of the cost table's first seed (the truth-trained agent's first), then the
    # other seeds
    first, truth, more = [], [], []
    shared = cost_seeds(scale)
    for spec in scale.agents:
        oracle = ("--detector", det, *osz) if spec.oracle == "detector" else ("--oracle", "truth", "--render-size", size)
        for seed in spec.seeds:
            run = _agent_dir(spec, seed)
            stages["agents"].append(_cmd("berryrl", "train", *oracle, *spec.args, "--seed", seed, "--out", run, "--quiet"))
            # the hybrid of the first seed only: the other seeds' evaluations are the agent's
            agent = ("--agent", f"{run}/best.pt", "--policies", "agent,hybrid" if seed == spec.seeds[0] else "agent")
            (first if seed == spec.seeds[0] else more).append(
                _cmd("berryrl", "eval", *agent, "--detector", det, *osz, *common, "--out", _eval_dir(Path(run).name, "detector")))
            if seed in shared and spec.role in ("headline", "truth"):  # the cost table's cells of this seed
                cmd = _cmd("berryrl", "eval", *agent, "--oracle", "truth", *common, "--out", _eval_dir(Path(run).name, "truth"))
                if seed == shared[0]:
                    truth.insert(0 if spec.role == "truth" else len(truth), cmd)
                else:
                    more.append(cmd)
    stages["evaluations"] += first + truth + more
    return stages


def command_line(cmd: list[str]) -> str:
    """A stage command as a user types it in the output folder."""
    return shlex.join(cmd)


# ---------------------------------------------------------------------------------------------------
# running the stages
# ---------------------------------------------------------------------------------------------------
def _settings(scale: Scale) -> dict:
    """What a run folder was made with, as its reproduce.json holds it (JSON: tuples become lists)."""
    return json.loads(json.dumps({"format": REPORT_FORMAT, "scale": asdict(scale)}))


def _comparable(settings) -> dict:
    """Settings as compared on a rerun: the scale's words (budget, notes) left out."""
    if not isinstance(settings, dict) or not isinstance(settings.get("scale"), dict):
        return {"unreadable": settings}
    return {**settings, "scale": {k: v for k, v in settings["scale"].items() if k not in ("budget", "notes")}}


def _run(cmd: list[str], out: Path, log, env: dict) -> None:
    argv = [sys.executable, "-m", cmd[0], *cmd[1:]]
    log.write(f"$ {command_line(cmd)}\n")
    log.flush()
    t0 = time.monotonic()
    p = subprocess.run(argv, cwd=out, stdout=log, stderr=subprocess.STDOUT, env=env)
    log.write(f"# exit {p.returncode} after {time.monotonic() - t0:.1f} s\n")
    log.flush()
    if p.returncode != 0:
        raise RLError(f"`{command_line(cmd)}` failed (exit {p.returncode}); its output: "
                      f"{out / 'logs'}/{log.name.rsplit('/', 1)[-1]}")


CHECKPOINT_OF = {("berryrl", "train"): "agent.pt", ("berrydet", "train"): "last.pt"}  # what --resume reads


def _resumable(cmd: list[str], out: Path) -> list[str]:
    """A stage command continued from what a killed run of it wrote: a training with a checkpoint
    resumes; one killed before its first checkpoint starts afresh."""
    ckpt = CHECKPOINT_OF.get((cmd[0], cmd[1]))
    if ckpt is None or "--out" not in cmd:
        return cmd
    where = out / cmd[cmd.index("--out") + 1]
    if (where / ckpt).exists():
        return cmd + ["--resume"]
    if where.exists():
        shutil.rmtree(where)  # nothing to continue from
    return cmd


def _finished_command(cmd: list[str], out: Path) -> bool:
    """Whether a stage command's output is already complete (a stage killed between two commands)."""
    args = cmd[1:]
    where = out / args[args.index("--out") + 1] if "--out" in args else None
    if where is None:
        return False
    if cmd[0] == "berrydata":
        try:
            return json.loads((where / "dataset.json").read_text()).get("complete") is True
        except (OSError, ValueError):
            return False
    if cmd[0] == "berryrl" and args[0] == "eval" or cmd[0] == "berrydet" and args[0] == "eval":
        name = "results.json" if cmd[0] == "berryrl" else "metrics.json"
        return (where / name).exists()  # written last
    return False


def reproduce(out, scale: str = "smoke", stages: list[str] | None = None, progress: Callable[[str], None] | None = None,
              threads: int | None = None) -> Path:
    """Run the stages of ``scale`` (``SCALES``) in ``out`` that are not finished yet (``stages``: only
    these), and return the path of REPORT.md. ``progress(line)`` hears each command as it starts."""
    if scale not in SCALES:
        raise RLError(f"unknown scale {scale!r} (known: {', '.join(SCALES)})")
    if stages is not None:
        bad = [s for s in stages if s not in STAGES]
        if bad:
            raise RLError(f"unknown stage {bad[0]!r} (stages: {', '.join(STAGES)})")
    sc = SCALES[scale]
    out = Path(out).resolve()
    settings = _settings(sc)
    marker = out / "reproduce.json"
    if marker.exists():
        try:
            have = json.loads(marker.read_text())
        except (OSError, ValueError) as e:
            raise RLError(f"{marker} is unreadable ({e}); choose another --out") from None
        if _comparable(have) != _comparable(settings):
            was = have.get("scale", {}).get("name", "?") if isinstance(have, dict) else "?"
            raise RLError(f"{out} was made by `berryrl reproduce --scale {was}` with other settings; "
                          "choose another --out (or rerun it with its own scale)")
    elif out.exists() and any(out.iterdir()):
        raise RLError(f"{out} is not empty and holds no reproduce run; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(marker, settings, indent=2)
    (out / "logs").mkdir(exist_ok=True)
    (out / "stages").mkdir(exist_ok=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    commands = plan(sc)
    for stage in STAGES:
        if stages is not None and stage not in stages:
            continue
        done = out / "stages" / f"{stage}.json"
        if done.exists() and stage != "report":  # the report is always written afresh from the files
            continue
        t0 = time.monotonic()
        if stage == "report":
            if progress:
                progress("report: REPORT.md")
            write_report(out, sc)
            ran = []
        else:
            ran = []
            partial = out / "stages" / f"{stage}.partial.json"  # the commands of a stage in progress that finished
            state = json.loads(partial.read_text()) if partial.exists() else {"done": [], "minutes": 0.0}
            finished, t0 = state["done"], t0 - 60.0 * state["minutes"]  # a resumed stage's minutes add up
            with open(out / "logs" / f"{stage}.log", "a") as log:
                for cmd in commands[stage]:
                    line = command_line(cmd)
                    if line in finished or _finished_command(cmd, out):
                        continue
                    cmd = _resumable(cmd, out)
                    if progress:
                        progress(f"{stage}: {command_line(cmd)}")
                    _run(cmd, out, log, env)
                    ran.append(command_line(cmd))
                    finished.append(line)
                    atomic_write_json(partial, {"stage": stage, "done": finished,
                                                "minutes": (time.monotonic() - t0) / 60.0}, indent=2)
        atomic_write_json(done, {"stage": stage, "commands": [command_line(c) for c in commands.get(stage, [])],
                                 "ran_now": ran, "minutes": (time.monotonic() - t0) / 60.0}, indent=2)
        (out / "stages" / f"{stage}.partial.json").unlink(missing_ok=True)
    return out / "REPORT.md"


# ---------------------------------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------------------------------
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
    return {r["policy"]: r for r in _read_json(folder / "results.json")["policies"]}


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


def write_report(out: Path, scale: Scale) -> dict:
    """REPORT.md, figures/ and report.json from the stages' files in ``out``; every number read from a
    file the stages wrote, each table row naming its command and files."""
    import numpy as np

    from . import report as rep
    from . import stats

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

    base_det = _eval_dir("baselines", "detector")
    missing: list[str] = []
    bdet = _rows(out / base_det, stats.BASELINES, missing)
    specs = {s.role: s for s in scale.agents}
    head, paper, truth = specs["headline"], specs["paper"], specs["truth"]

    def agent_eval(spec, seed, oracle):
        return _eval_dir(Path(_agent_dir(spec, seed)).name, oracle)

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
         "| figure | the paper | ours | from |", "|---|---|---|---|"]
    L += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in paper_rows]
    L += ["", "## The detector", "", "![ripe PR curves](figures/pr_curve_ripe.png)", "",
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
        L += [f"## Seeds of {title} ({spec.label})", "",
              "| seed | agent return | agent steps to first reward | hybrid return | hybrid steps | from |",
              "|---|---|---|---|---|---|"]
        L += [f"| {x['seed']} | {_fmt(x['agent_return'])} | {_fmt(x['agent_steps'])} | {_fmt(x['hybrid_return'])} | "
              f"{_fmt(x['hybrid_steps'])} | {src(x['folder'])} |" for x in rows]
        for key, what in (("agent_return", "agent return"), ("agent_steps", "agent steps")):
            m, sd = spread(rows, key)
            L.append(f"| mean ± sd over {len(rows)} seeds: {what} | {_fmt(m)} ± {_fmt(sd)} | | | | |")
        L.append("")
    L += ["## What the detector's errors cost the agent", "",
          "Our recipe trained with the truth oracle or with the detector, each evaluated with either (seed"
          f"{'s' if len(shared) > 1 else ''} {', '.join(map(str, shared))}, the same {scale.episodes} plants); "
          "beside it, the detector's verdicts against the "
          "truth's on every view those evaluations visited: false rewards (rewarded views the truth would "
          "not reward, 1 − precision) and missed rewards (views the truth rewards that the detector does not, "
          "1 − recall).", "",
          "| policy | seed | trained with | evaluated with | mean return (95 %) | steps to first reward (95 %) | no reward "
          "| false / missed rewards on visited views | from |", "|---|---|---|---|---|---|---|---|---|"]
    for c in cost:
        orc = (f"{_fmt(c['false_reward_rate'], pct=True)} / {_fmt(c['missed_reward_rate'], pct=True)} of {c['views']}"
               if c["evaluated"] == "detector" else "–")
        L.append(f"| {c['policy']} | {c['seed']} | {c['trained']} | {c['evaluated']} | {_pm(c, 'mean_return', 'return_ci95')} | "
                 f"{_pm(c, 'mean_steps_to_reward', 'steps_ci95')} | {_fmt(c['share_without_reward'], pct=True)} | "
                 f"{orc} | {src(c['folder'])} |")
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
    data = {"format": REPORT_FORMAT, "scale": scale.name, "not_evaluated": missing, "paper_rows": paper_rows, "detector": {
        k: det_m[k] for k in ("AP", "AP50", "AP75", "per_class", "operating_point")}, "evaluation": table,
        "headline": heads, "paper_agent_headline": pheads, "seeds": seeds, "paper_seeds": paper_seeds, "cost": cost,
        "truth_agent_return_lost_with_detector": loss, "truth_agent_return_lost_by_seed": [
            {"seed": a, "lost": b} for a, b in zip(shared, loss_by_seed)]}
    atomic_write_json(out / "report.json", data, indent=2)
    return data
