"""The ``berryrl`` command line: thin over the library; user errors are one line and exit status 2."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import click

from . import __version__
from berrydata.errors import OneLineGroup, one_line_errors

from .errors import RLError


def _env_default(name: str):
    """The default of ``EnvConfig.name``: one default per setting, the library's."""
    from berrydet.config import default_of

    from .env import EnvConfig

    return default_of(EnvConfig, name)


def _train_default(name: str):
    """The default of ``ddpg.train``'s keyword ``name``."""
    import inspect

    from .ddpg import train

    return inspect.signature(train).parameters[name].default


def _env_options(image_size, render_size, frame_stack, previous_pose, observe_confidence, observe_boxes,
                 max_steps) -> dict:
    opts = {"image_size": image_size, "frame_stack": frame_stack, "previous_pose": previous_pose,
            "observe_confidence": observe_confidence, "max_steps": max_steps}
    if observe_boxes:
        opts["observe_boxes"] = observe_boxes
    if render_size:
        opts["render_size"] = render_size
    return opts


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


def env_options_decorator(fn):
    for opt in reversed([
        click.option("--detector", type=click.Path(dir_okay=False), help="berrydet checkpoint: the reward oracle."),
        click.option("--oracle", type=click.Choice(["truth"]), help="Ground-truth oracle from exact visibility."),
        click.option("--image-size", default=_env_default("image_size"), show_default=True,
                     type=click.IntRange(16, 1024), help="Observation side, px."),
        click.option("--render-size", default=None, type=int,
                     help="Rendered side, px [default: the detector's input size; with --oracle truth the image size]."),
        click.option("--frame-stack", default=_env_default("frame_stack"), show_default=True, type=click.IntRange(1, 16),
                     help="Frames in the observation."),
        click.option("--previous-pose", is_flag=True, help="Add the previous pose to the joints."),
        click.option("--observe-confidence", is_flag=True,
                     help="Add the oracle's ripe confidence on the current frame to the joints (what π4/π5 see)."),
        click.option("--observe-boxes", default=_env_default("observe_boxes"), show_default=True, type=click.IntRange(0, 8),
                     help="Add the oracle's K best ripe boxes (cx, cy, w, h, score) to the joints (what π5 steers by)."),
        click.option("--max-steps", default=_env_default("max_steps"), show_default=True, type=click.IntRange(min=1),
                     help="Training episode length (truncated, bootstrapped); validation and `berryrl eval` run "
                          "the paper's 100 steps whatever it is."),
    ]):
        fn = opt(fn)
    return fn


@click.group(cls=OneLineGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="berryrl")
def main():
    """Viewpoint optimisation for strawberry harvesting: train a DDPG agent, evaluate it against the
    paper's baselines. The environment is gymnasium's ``berryrl/Viewpoint-v0``."""


@main.command()
@env_options_decorator
@click.option("--preset", default="paper", show_default=True, type=click.Choice(["paper", "modern"]))
@click.option("--steps", required=True, type=click.IntRange(min=1), help="Environment steps to train for.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Run folder.")
@click.option("--seed", default=_train_default("seed"), show_default=True, type=int)
@click.option("--warmup", default=None, type=int, help="Random warm-up steps [default: the preset's].")
@click.option("--buffer", default=None, type=int, help="Replay capacity, transitions [default: the preset's].")
@click.option("--batch", default=None, type=int, help="Batch size [default: the preset's].")
@click.option("--gamma", default=None, type=float, help="Discount factor [default: the preset's, 0.99].")
@click.option("--pre-tanh-l2", default=None, type=float,
              help="Weight of the actor's pre-tanh L2 penalty (keeps it out of saturation) [default: 0, off].")
@click.option("--updates-per-step", default=None, type=float, help="Updates per environment step [default: 1].")
@click.option("--demos", default=0, show_default=True, type=click.IntRange(min=0),
              help="Plan demonstrations on this many training plants first (ways to a first reward, see "
                   "--demo-planner; cached in OUT/demos.npz) and learn from them too (DDPGfD) [0: off].")
@click.option("--demo-planner", default="nearest", show_default=True, type=click.Choice(["nearest", "path"]),
              help="nearest: each plant's own shortest way to a reward (omniscient); path: one search path for "
                   "every plant, the best on those plants' reward maps (what a policy can follow from the pose "
                   "and the confidence alone).")
@click.option("--demo-miss-cost", default=None, type=float,
              help="The path planner's cost of a plant its path never rewards, in steps: lower favours the "
                   "plants rewarded near the start over reaching more of them [default: 26, the path's 16 "
                   "steps + 10].")
@click.option("--demo-share", default=None, type=float,
              help="Share of each batch drawn from the demonstrations [default with --demos: 0.25].")
@click.option("--bc-weight", default=None, type=float,
              help="Weight of the Q-filtered behaviour-cloning term on them, relative to mean |Q| "
                   "[default with --demos: berryrl.demos.DEMO_BC_WEIGHT, 0.4, TD3+BC's].")
@click.option("--serial", is_flag=True,
              help="One process, deterministic: the learner steps the --actors environments itself, together, "
                   "one batched oracle call for all (default: actor processes and learner in parallel).")
@click.option("--actors", default=_train_default("actors"), show_default=True, type=click.IntRange(min=1),
              help="Environments feeding the one learner, each in its own actor process (with --serial: "
                   "stepped together in this one); the update ratio stays exact. A bigger machine: cores - 1.")
@click.option("--max-minutes", default=None, type=float, help="Stop cleanly after this much wall time.")
@click.option("--checkpoint-every", default=_train_default("checkpoint_every"), show_default=True,
              type=click.IntRange(min=1), help="Steps between checkpoints.")
@click.option("--validate-episodes", default=_train_default("validate_episodes"), show_default=True,
              type=click.IntRange(min=0),
              help="Validation plants run at each checkpoint; the best by mean return is kept as best.pt (0: off).")
@click.option("--keep-checkpoints", is_flag=True, help="Also keep every checkpoint as checkpoints/agent-STEP.pt.")
@click.option("--device", default=None, help="torch device of the learner (default: cuda when present, else cpu).")
@click.option("--oracle-device", default=None,
              help="torch device of the detector oracle in the actors (default: --device's).")
@click.option("--oracle-size", default=None, type=click.IntRange(min=32),
              help="Run the detector oracle at this input side, px, a multiple of 32 (the frame is "
                   "rendered at it) [default: the detector's training size].")
@click.option("--renderer", type=click.Choice(["auto", "gl", "tiny"]), default=None,
              help="berrydata's renderer: gl (OpenGL, headless EGL), tiny (pybullet TinyRenderer) or auto "
                   "(gl where a context can be made) [default: auto].")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its agent.pt.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@one_line_errors
def train(detector, oracle, image_size, render_size, frame_stack, previous_pose, observe_confidence, observe_boxes,
          max_steps, preset, steps, out, seed, warmup, buffer, batch, gamma, pre_tanh_l2, updates_per_step, demos,
          demo_planner, demo_miss_cost, demo_share, bc_weight, serial, actors, max_minutes,
          checkpoint_every, validate_episodes, keep_checkpoints, device, oracle_device, oracle_size, renderer, resume,
          quiet):
    """Train a DDPG agent; OUT gets progress.csv, returns.png, agent.pt (latest), best.pt (best on the
    validation plants), validation.csv and config.json (and demos.npz with --demos)."""
    import os
    import time

    from berrydet.train import pick_device

    from . import ddpg
    from .env import ViewpointEnv, evaluation_options

    if not demos and (demo_share or bc_weight or demo_planner != "nearest"):
        raise RLError("--demo-planner, --demo-share and --bc-weight need --demos N")
    if demo_miss_cost is not None and demo_planner != "path":
        raise RLError("--demo-miss-cost needs --demo-planner path")
    if demo_miss_cost is not None and not (0 < demo_miss_cost < float("inf")):
        raise RLError(f"--demo-miss-cost must be a positive number, got {demo_miss_cost}")
    if demos:
        from .demos import DEMO_BC_WEIGHT, DEMO_SHARE

        demo_share = DEMO_SHARE if demo_share is None else demo_share
        bc_weight = DEMO_BC_WEIGHT if bc_weight is None else bc_weight
        if demo_share <= 0:
            raise RLError(f"--demo-share must be > 0 with --demos, got {demo_share}")
    src = _oracle(detector, oracle)
    if src == "truth" and (oracle_size or oracle_device):
        raise RLError("--oracle-size and --oracle-device are a detector oracle's: give --detector CKPT")
    dev = str(pick_device(device))
    odev = str(pick_device(oracle_device)) if oracle_device else dev
    opts = _env_options(image_size, render_size, frame_stack, previous_pose, observe_confidence, observe_boxes,
                        max_steps)
    if oracle_size:
        opts["oracle_size"] = oracle_size
    if renderer:
        opts["renderer"] = renderer
    cfg = ddpg.preset(preset, warmup=warmup, buffer=buffer, batch=batch, gamma=gamma, pre_tanh_l2=pre_tanh_l2,
                      updates_per_step=updates_per_step, demo_share=demo_share, bc_weight=bc_weight)
    ViewpointEnv(src, device=odev, **opts).close()  # bad options fail here, in one line
    out_p = Path(out)
    if out_p.exists() and any(out_p.iterdir()) and not resume:
        raise RLError(f"{out} is not empty: use --resume to continue it or choose another --out")
    make_env = functools.partial(ViewpointEnv, src, device=odev, **opts)
    make_validation_env = functools.partial(ViewpointEnv, src, device=odev, **evaluation_options(opts))
    demo_list = None
    if demos:
        from . import demos as demos_mod

        t0 = time.monotonic()
        out_p.mkdir(parents=True, exist_ok=True)
        demo_list = demos_mod.plan_or_load(out_p / "demos.npz", make_env, demos, {"oracle": src, **opts}, seed,
                                           workers=min(2, os.cpu_count() or 1), progress=not quiet,
                                           planner=demo_planner, miss_cost=demo_miss_cost)
        if not demo_list:
            raise RLError(f"no demonstration found on {demos} training plants (none rewarded within reach)")
        if max_minutes is not None:  # planning counts against the training budget
            max_minutes = max(max_minutes - (time.monotonic() - t0) / 60.0, 0.0)
    summary = ddpg.train(make_env, cfg, steps, out, seed=seed, parallel=not serial, device=dev, resume=resume,
                         checkpoint_every=checkpoint_every, env_options={"oracle": src, **opts},
                         progress=not quiet, max_minutes=max_minutes, validate_episodes=validate_episodes,
                         keep_checkpoints=keep_checkpoints, make_validation_env=make_validation_env, demos=demo_list,
                         actors=actors)
    click.echo(json.dumps(summary, indent=2))


@main.command("eval")
@click.option("--agent", "agent_path", type=click.Path(dir_okay=False), help="berryrl agent checkpoint (agent.pt).")
@click.option("--detector", type=click.Path(dir_okay=False), help="berrydet checkpoint: the reward oracle.")
@click.option("--oracle", type=click.Choice(["truth"]), help="Ground-truth oracle from exact visibility.")
@click.option("--episodes", default=100, show_default=True, type=click.IntRange(min=1),
              help="Unseen plants, the same for every policy.")
@click.option("--plants", default="evaluation", show_default=True, type=click.Choice(["evaluation", "validation"]),
              help="evaluation: the unseen plants of the paper's evaluation; validation: the plants berryrl train "
                   "validates on (choose between agents there, then evaluate the one chosen).")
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
def eval_(agent_path, detector, oracle, episodes, plants, out, policies, render_size, max_steps, seed, workers,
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
                                    progress=None if quiet else progress, oracle_size=oracle_size)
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
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder of the whole run.")
@click.option("--scale", default="smoke", show_default=True, type=click.Choice(["smoke", "cpu", "full"]),
              help="smoke: every stage at toy sizes, minutes; cpu: the paper's dataset and detector, the paper's "
                   "agent (25 min), four 8-minute agents and 100 evaluation plants on 2 cores "
                   "(berryrl.reproduce.SCALES); full: the paper's scale, for a GPU machine.")
@click.option("--stage", "stages", multiple=True, type=click.Choice(["dataset", "detector", "agents", "evaluations",
                                                                     "report"]),
              help="Run only this stage (repeatable) [default: every stage not finished yet].")
@click.option("--dry-run", is_flag=True, help="Print the commands of every stage and stop.")
@one_line_errors
def reproduce(out, scale, stages, dry_run):
    """Reproduce the paper end to end: collect its dataset, train and evaluate the detector, train the
    agents, evaluate every policy, and write OUT/REPORT.md (the paper's figures beside ours, each row
    naming its command and files).

    Each stage is marked finished in OUT/stages/; rerunning the command skips finished stages and
    continues a killed one. The stages' commands and their output are in OUT/logs/.
    """
    from . import reproduce as rp

    if dry_run:
        for stage, cmds in rp.plan(rp.SCALES[scale]).items():
            click.echo(f"# {stage}")
            for c in cmds:
                click.echo(rp.command_line(c))
        return
    path = rp.reproduce(out, scale, list(stages) or None, progress=lambda line: click.echo(line, err=True))
    click.echo(f"wrote {path}")


if __name__ == "__main__":  # pragma: no cover
    main()
