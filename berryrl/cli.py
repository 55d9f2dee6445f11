"""The ``berryrl`` command line: thin over the library; user errors are one line and exit status 2."""

from __future__ import annotations

import json
from pathlib import Path

import click

from . import __version__
from berrydata.errors import OneLineGroup, one_line_errors
from berrydata.options import options_from, resolve

from .errors import RLError


def _oracle(detector, oracle) -> str:
    if detector and oracle == "truth":
        raise RLError("give either --detector CKPT or --oracle truth, not both")
    if detector:
        if not Path(detector).is_file():
            raise RLError(f"detector checkpoint {detector} does not exist")
        return str(detector)
    if oracle != "truth":
        raise RLError("a reward oracle is needed: --detector CKPT (the paper's) or --oracle truth")
    return "truth"


def _env_config():
    from .env import EnvConfig

    return EnvConfig


def _train_config():
    from .config import TrainConfig

    return TrainConfig


def _preset_defaults() -> dict:
    """Each environment option that a preset sets, as --help shows its default: every preset's value."""
    from berrydata.options import default_of

    from .config import PRESET_ENV

    names = {k for env in PRESET_ENV.values() for k in env}
    return {n: "the preset's: " + ", ".join(f"{p} {env.get(n, default_of(_env_config(), n))}"
                                            for p, env in PRESET_ENV.items()) for n in names}


@click.group(cls=OneLineGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="berryrl")
def main():
    """Viewpoint optimisation for strawberry harvesting: train a DDPG agent, evaluate it against the
    paper's baselines. The environment is gymnasium's ``berryrl/Viewpoint-v0``."""


@main.command()
@click.option("--detector", type=click.Path(dir_okay=False), help="berrydet checkpoint: the reward oracle.")
@click.option("--oracle", type=click.Choice(["truth"]), help="Ground-truth oracle from exact visibility.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Run folder.")
@options_from(_train_config())
@options_from(_env_config(), shown=_preset_defaults())
@click.option("--resume", is_flag=True, help="Continue the run in --out from its agent.pt (the same preset and flags).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@one_line_errors
def train(detector, oracle, out, resume, quiet, **given):
    """Train a DDPG agent; OUT gets progress.csv, returns.png, agent.pt (latest), best.pt (best on the
    validation plants), validation.csv and config.json (the preset's name and every resolved field; and
    demos.npz with --demos).

    Without flags it trains the best preset measured (--preset berry: modern DDPG on a 64 px image and
    the oracle's confidence); --preset paper is the paper's agent, exact. Flags override single fields."""
    from .config import TrainConfig
    from .ddpg import run

    cfg = resolve(TrainConfig, given, out=out, resume=resume)
    src = _oracle(detector, oracle)
    summary = run(cfg, src, cfg.env(given), progress=not quiet)
    click.echo(json.dumps(summary, indent=2))


@main.command("eval")
@click.option("--agent", "agent_path", type=click.Path(dir_okay=False), help="berryrl agent checkpoint (agent.pt).")
@click.option("--detector", type=click.Path(dir_okay=False), help="berrydet checkpoint: the reward oracle.")
@click.option("--oracle", type=click.Choice(["truth"]), help="Ground-truth oracle from exact visibility.")
@click.option("--episodes", default=100, show_default=True, type=click.IntRange(min=1),
              help="Unseen plants, the same for every policy.")
@click.option("--plants", default="evaluation", show_default=True, type=click.Choice(["evaluation", "validation", "test"]),
              help="validation: the plants every choice is made on (berryrl train validates on the first "
                   "--validate-episodes of them); test: the final-test plants, scored once per reported figure after "
                   "every choice; evaluation: the paper's evaluation plants, every earlier figure's (a development set). "
                   "berryrl.protocol.")
@click.option("--first-plant", default=0, show_default=True, type=click.IntRange(min=0),
              help="Start at this plant of the set (e.g. past the validation plants a best.pt was chosen on).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--policies", default=None, help="Comma-separated subset [default: all].")
@click.option("--render-size", default=None, type=int, help="Rendered side, px [default: the oracle's, else the agent's].")
@click.option("--max-steps", default=None, type=click.IntRange(min=1),
              help="Episode length [default: the paper's 100, whatever the agent was trained on].")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--workers", default=None, type=click.IntRange(min=1), help="Processes [default: usable cores].")
@click.option("--trajectories", default=4, show_default=True, type=click.IntRange(min=0),
              help="Episodes drawn per policy.")
@click.option("--renderer", type=click.Choice(["auto", "gl", "tiny"]), default=None,
              help="berrydata's renderer: gl (OpenGL, headless EGL), tiny (pybullet TinyRenderer) or auto "
                   "(gl where a context can be made) [default: auto].")
@click.option("--device", default="cpu", show_default=True, help="torch device of the agent and detector.")
@click.option("--oracle-size", default=None, type=click.IntRange(min=32),
              help="Run the detector oracle at this input side, px [default: the detector's training size].")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@one_line_errors
def eval_(agent_path, detector, oracle, episodes, plants, first_plant, out, policies, render_size, max_steps, seed, workers,
          trajectories, device, oracle_size, renderer, quiet):
    """Evaluate the baselines (and an agent and the hybrid) on the same unseen plants.

    OUT gets results.csv, results.json, episodes.csv, trajectories.json, avg_return.png,
    timesteps_to_reward.png and trajectories_<policy>.png.
    """
    import os

    from . import report
    from .evaluate import run_evaluation

    src = _oracle(detector, oracle)
    if src == "truth" and oracle_size:
        raise RLError("--oracle-size is a detector oracle's: give --detector CKPT")
    want = [p.strip() for p in policies.split(",") if p.strip()] if policies else None
    bars = []  # made at the first finished episode, so that bad input fails before any bar is drawn

    def progress(_episode):
        if not bars:
            from tqdm import tqdm

            bars.append(tqdm(unit="episode", dynamic_ncols=True))
        bars[0].update(1)

    try:
        rows, meta = run_evaluation(out, src, agent_path, episodes, plants, want, render_size, max_steps, seed,
                                    workers or len(os.sched_getaffinity(0)), trajectories, device, renderer,
                                    progress=None if quiet else progress, oracle_size=oracle_size,
                                    first_plant=first_plant)
    finally:
        for b in bars:
            b.close()
    click.echo(report.summary_table(rows))
    if meta["headline"]:
        click.echo(json.dumps(meta["headline"], indent=2))


@main.command()
@click.argument("folders", nargs=-1, required=True, type=click.Path(file_okay=False))
@click.option("--policy", default="agent", show_default=True, help="The policy compared with the others.")
@click.option("--against", default=None, help="Comma-separated policies to compare it with [default: all others].")
@click.option("--out", default=None, type=click.Path(dir_okay=False), help="Also write the comparisons as JSON.")
@one_line_errors
def compare(folders, policy, against, out):
    """Compare a policy with others plant by plant, on the plants both reward.

    FOLDERS are "berryrl eval" output folders that ran the same episodes (seed, oracle, render size
    and episode length; the observation options may differ), e.g. an agent's evaluation and the
    baselines' run separately. The paper's steps metric leaves out each policy's own episodes without
    a reward; this measures two policies on the same plants.
    """
    from berrydata.atomic import atomic_write_text

    from . import report, stats

    results = report.merge_evals(folders)
    names = list(dict.fromkeys(r.policy for r in results))
    if policy not in names:
        raise RLError(f"no policy {policy!r} in {', '.join(folders)} (found: {', '.join(names)})")
    others = [n for n in names if n != policy]
    if against:
        want = [p.strip() for p in against.split(",") if p.strip()]
        bad = [p for p in want if p not in names or p == policy]
        if bad:
            raise RLError(f"cannot compare with {bad[0]!r} (found: {', '.join(others)})")
        others = want
    rows = [stats.paired_first_reward(results, policy, o) for o in others]
    click.echo(report.paired_table(rows))
    if out:
        atomic_write_text(out, json.dumps({"folders": list(folders), "policy": policy, "comparisons": rows}, indent=2))


@main.command()
@click.option("--row", "rows", multiple=True, metavar="NAME=FOLDERS",
              help="A configuration's row: NAME=FOLDER[,FOLDER...] (each a path or a quoted glob), berryrl eval "
                   "folders of the same agent configuration, one per training seed; every seed given is pooled. "
                   "Repeatable.")
@click.option("--baselines", default=None, type=click.Path(file_okay=False),
              help="A berryrl eval folder whose baselines become rows (one run each).")
@click.option("--policy", default="agent", show_default=True, help="The policy of the --row folders (agent or hybrid).")
@click.option("--versus", default=None, help="Comma-separated rows each agent row is compared with [default: the baselines].")
@click.option("--reps", default=2000, show_default=True, type=click.IntRange(min=100), help="Bootstrap resamples.")
@click.option("--seed", default=0, show_default=True, type=int, help="The bootstrap's seed.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@one_line_errors
def stats(rows, baselines, policy, versus, reps, seed, out):
    """Pool the training seeds of each configuration and compare configurations with intervals from
    rliable: per row the mean and the interquartile mean of the return and of the steps to the first
    reward (an episode without one counts max_steps + 1), with 95 % stratified-bootstrap intervals over
    seeds x plants; per agent row against each baseline the probability of improvement and the mean
    paired difference, each with its interval.

    OUT gets stats.csv, improvement.csv, stats.json, profile_return.png and profile_steps.png (rliable's
    performance profiles). Every folder must have run the same episodes (plants, seed, oracle); a row's
    folders must be one configuration (every training field but the seed).
    """
    from . import rlstats

    got = []
    for spec in rows:
        name, sep, folders = spec.partition("=")
        if not sep or not name or not folders:
            raise RLError(f"--row wants NAME=FOLDER[,FOLDER...], got {spec!r}")
        got.append(rlstats.load_row(name, rlstats.expand([f for f in folders.split(",") if f]), policy))
    if baselines:
        got = rlstats.load_baselines(baselines) + got
    if not got:
        raise RLError("give --row NAME=FOLDERS (and --baselines FOLDER)")
    want = [v.strip() for v in versus.split(",") if v.strip()] if versus else None
    result = rlstats.run_stats(got, out, reps, seed, want)
    click.echo(rlstats.table(result))


@main.command()
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder of the whole run.")
@click.option("--scale", default="smoke", show_default=True, type=click.Choice(["smoke", "cpu", "full"]),
              help="smoke: every stage at toy sizes, minutes; cpu: the paper's dataset and detector, the paper's "
                   "agent, the preset berry and its truth-trained twin, five seeds each at 25 min, 100 final-test "
                   "plants, on 2 cores (about 7.5 h measured with the preset berry's two at 8 min; --dry-run "
                   "prints the budgets; berryrl.reproduce.SCALES); full: the paper's scale, for a GPU machine.")
@click.option("--stage", "stages", multiple=True, type=click.Choice(["dataset", "detector", "agents", "evaluations",
                                                                     "report"]),
              help="Run only this stage (repeatable) [default: every stage not finished yet].")
@click.option("--dry-run", is_flag=True, help="Print the scale's training budgets, its measured time and the "
              "commands of every stage, and stop.")
@one_line_errors
def reproduce(out, scale, stages, dry_run):
    """Reproduce the paper end to end: collect its dataset, train and evaluate the detector, train the
    agents, evaluate every policy, and write OUT/REPORT.md (the paper's figures beside ours, each row
    naming its command and files).

    Each stage is marked finished in OUT/stages/; rerunning the command skips finished stages and
    continues a killed one. The stages' commands and their output are in OUT/logs/. A run moves to
    another machine of the same type without its *.pt files, dataset/images/ and dataset/annotations/:
    the dataset and the detector are made again where needed, and must come out the same bytes as the
    markers record.
    """
    from . import reproduce as rp

    if dry_run:
        for line in rp.SCALES[scale].time_lines():
            click.echo(f"# {line}")
        for stage, cmds in rp.plan(rp.SCALES[scale]).items():
            click.echo(f"# {stage}")
            for c in cmds:
                click.echo(rp.command_line(c))
        return
    path = rp.reproduce(out, scale, list(stages) or None, progress=lambda line: click.echo(line, err=True))
    click.echo(f"wrote {path}")


if __name__ == "__main__":  # pragma: no cover
    main()
