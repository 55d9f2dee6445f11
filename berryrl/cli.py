"""The ``berryrl`` command line: thin over the library; user errors are one line and exit status 2."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import click

from . import __version__
from berrydata.errors import one_line_errors

from .errors import RLError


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
        click.option("--image-size", default=256, show_default=True, type=int, help="Observation side, px."),
        click.option("--render-size", default=None, type=int,
                     help="Rendered side, px [default: the detector's input size; with --oracle truth the image size]."),
        click.option("--frame-stack", default=1, show_default=True, type=int, help="Frames in the observation."),
        click.option("--previous-pose", is_flag=True, help="Add the previous pose to the joints."),
        click.option("--observe-confidence", is_flag=True,
                     help="Add the oracle's ripe confidence on the current frame to the joints (what π4/π5 see)."),
        click.option("--observe-boxes", default=0, show_default=True, type=int,
                     help="Add the oracle's K best ripe boxes (cx, cy, w, h, score) to the joints (what π5 steers by)."),
        click.option("--max-steps", default=100, show_default=True, type=int,
                     help="Training episode length (truncated, bootstrapped); validation and `berryrl eval` run "
                          "the paper's 100 steps whatever it is."),
    ]):
        fn = opt(fn)
    return fn


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="berryrl")
def main():
    """Viewpoint optimisation for strawberry harvesting: train a DDPG agent, evaluate it against the
    paper's baselines. The environment is gymnasium's ``berryrl/Viewpoint-v0``."""


@main.command()
@env_options_decorator
@click.option("--preset", default="paper", show_default=True, type=click.Choice(["paper", "modern"]))
@click.option("--steps", required=True, type=int, help="Environment steps to train for.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Run folder.")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--warmup", default=None, type=int, help="Random warm-up steps [default: the preset's].")
@click.option("--buffer", default=None, type=int, help="Replay capacity, transitions [default: the preset's].")
@click.option("--batch", default=None, type=int, help="Batch size [default: the preset's].")
@click.option("--gamma", default=None, type=float, help="Discount factor [default: the preset's, 0.99].")
@click.option("--pre-tanh-l2", default=None, type=float,
              help="Weight of the actor's pre-tanh L2 penalty (keeps it out of saturation) [default: 0, off].")
@click.option("--updates-per-step", default=None, type=float, help="Updates per environment step [default: 1].")
@click.option("--demos", default=0, show_default=True, type=int,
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
                   "[default with --demos: 0.4, TD3+BC's].")
@click.option("--serial", is_flag=True, help="One process, deterministic (default: actor and learner in parallel).")
@click.option("--max-minutes", default=None, type=float, help="Stop cleanly after this much wall time.")
@click.option("--checkpoint-every", default=5000, show_default=True, type=int, help="Steps between checkpoints.")
@click.option("--validate-episodes", default=5, show_default=True, type=int,
              help="Validation plants run at each checkpoint; the best by mean return is kept as best.pt (0: off).")
@click.option("--keep-checkpoints", is_flag=True, help="Also keep every checkpoint as checkpoints/agent-STEP.pt.")
@click.option("--device", default=None, help="torch device (default: cuda when present, else cpu).")
@click.option("--renderer", type=click.Choice(["auto", "gl", "tiny"]), default=None,
              help="berrydata's renderer: gl (OpenGL, headless EGL), tiny (pybullet TinyRenderer) or auto "
                   "(gl where a context can be made) [default: auto].")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its agent.pt.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@one_line_errors
def train(detector, oracle, image_size, render_size, frame_stack, previous_pose, observe_confidence, observe_boxes,
          max_steps, preset, steps, out, seed, warmup, buffer, batch, gamma, pre_tanh_l2, updates_per_step, demos,
          demo_planner, demo_miss_cost, demo_share, bc_weight, serial, max_minutes,
          checkpoint_every, validate_episodes, keep_checkpoints, device, renderer, resume, quiet):
    """Train a DDPG agent; OUT gets progress.csv, returns.png, agent.pt (latest), best.pt (best on the
    validation plants), validation.csv and config.json (and demos.npz with --demos)."""
    import os
    import time

    from berrydet.train import pick_device

    from . import ddpg
    from .env import ViewpointEnv, evaluation_options

    if steps < 1:
        raise RLError(f"--steps must be >= 1, got {steps}")
    if validate_episodes < 0 or checkpoint_every < 1:
        raise RLError("--validate-episodes must be >= 0 and --checkpoint-every >= 1")
    if demos < 0:
        raise RLError(f"--demos must be >= 0, got {demos}")
    if not demos and (demo_share or bc_weight or demo_planner != "nearest"):
        raise RLError("--demo-planner, --demo-share and --bc-weight need --demos N")
    if demo_miss_cost is not None and demo_planner != "path":
        raise RLError("--demo-miss-cost needs --demo-planner path")
    if demo_miss_cost is not None and not (0 < demo_miss_cost < float("inf")):
        raise RLError(f"--demo-miss-cost must be a positive number, got {demo_miss_cost}")
    if demos:
        demo_share = 0.25 if demo_share is None else demo_share
        bc_weight = 0.4 if bc_weight is None else bc_weight
        if demo_share <= 0:
            raise RLError(f"--demo-share must be > 0 with --demos, got {demo_share}")
    src = _oracle(detector, oracle)
    dev = str(pick_device(device))
    opts = _env_options(image_size, render_size, frame_stack, previous_pose, observe_confidence, observe_boxes,
                        max_steps)
    if renderer:
        opts["renderer"] = renderer
    cfg = ddpg.preset(preset, warmup=warmup, buffer=buffer, batch=batch, gamma=gamma, pre_tanh_l2=pre_tanh_l2,
                      updates_per_step=updates_per_step, demo_share=demo_share, bc_weight=bc_weight)
    ViewpointEnv(src, device=dev, **opts).close()  # bad options fail here, in one line
    out_p = Path(out)
    if out_p.exists() and any(out_p.iterdir()) and not resume:
        raise RLError(f"{out} is not empty: use --resume to continue it or choose another --out")
    make_env = functools.partial(ViewpointEnv, src, device=dev, **opts)
    make_validation_env = functools.partial(ViewpointEnv, src, device=dev, **evaluation_options(opts))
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
                         keep_checkpoints=keep_checkpoints, make_validation_env=make_validation_env, demos=demo_list)
    click.echo(json.dumps(summary, indent=2))


def make_policies(env, agent_path=None, device="cpu"):
    """The baselines, then the agent and the hybrid when an agent checkpoint is given (picklable for workers)."""
    from .policies import AgentPolicy, HybridPolicy, baselines

    cfg = env.unwrapped.config
    pols = baselines(cfg.workspace, cfg.action_bound)
    if agent_path:
        from .ddpg import load_agent

        agent, _ = load_agent(agent_path, device)
        pols += [AgentPolicy(agent, cfg.workspace, cfg.action_bound), HybridPolicy(agent, cfg.workspace, cfg.action_bound)]
    return pols


@main.command("eval")
@click.option("--agent", "agent_path", type=click.Path(dir_okay=False), help="berryrl agent checkpoint (agent.pt).")
@click.option("--detector", type=click.Path(dir_okay=False), help="berrydet checkpoint: the reward oracle.")
@click.option("--oracle", type=click.Choice(["truth"]), help="Ground-truth oracle from exact visibility.")
@click.option("--episodes", default=100, show_default=True, type=int, help="Unseen plants, the same for every policy.")
@click.option("--plants", default="evaluation", show_default=True, type=click.Choice(["evaluation", "validation"]),
              help="evaluation: the unseen plants of the paper's evaluation; validation: the plants berryrl train "
                   "validates on (choose between agents there, then evaluate the one chosen).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--policies", default=None, help="Comma-separated subset [default: all].")
@click.option("--render-size", default=None, type=int, help="Rendered side, px [default: the oracle's, else the agent's].")
@click.option("--max-steps", default=100, show_default=True, type=int,
              help="Episode length (the paper's 100, whatever the agent was trained on).")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--workers", default=None, type=int, help="Processes [default: usable cores].")
@click.option("--trajectories", default=4, show_default=True, type=int, help="Episodes drawn per policy.")
@click.option("--renderer", type=click.Choice(["auto", "gl", "tiny"]), default=None,
              help="berrydata's renderer: gl (OpenGL, headless EGL), tiny (pybullet TinyRenderer) or auto "
                   "(gl where a context can be made) [default: auto].")
@click.option("--device", default="cpu", show_default=True, help="torch device of the agent and detector.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@one_line_errors
def eval_(agent_path, detector, oracle, episodes, plants, out, policies, render_size, max_steps, seed, workers,
          trajectories, device, renderer, quiet):
    """Evaluate the baselines (and an agent and the hybrid) on the same unseen plants.

    OUT gets results.csv, results.json, episodes.csv, trajectories.json, avg_return.png,
    timesteps_to_reward.png and trajectories_<policy>.png.
    """
    import os

    from berrydata.collect import plant_rng
    from berrydata.plant import generate_plant

    from . import evaluate as ev
    from .env import EVAL_PLANT_BASE, VALID_PLANT_BASE, ViewpointEnv, evaluation_options

    src = _oracle(detector, oracle)
    if episodes < 1:
        raise RLError(f"--episodes must be >= 1, got {episodes}")
    if max_steps < 1:
        raise RLError(f"--max-steps must be >= 1, got {max_steps}")
    opts = {"image_size": 64}
    if agent_path:
        from .ddpg import load_agent

        _, c = load_agent(agent_path)
        opts = {k: v for k, v in c["env"].items() if k != "oracle"}
        if src != "truth":
            opts.pop("render_size", None)  # the detector's input size
    if render_size:
        opts["render_size"] = render_size
    if renderer:
        opts["renderer"] = renderer
    opts = evaluation_options(opts, max_steps)
    opts["split"] = "eval"
    env = ViewpointEnv(src, device=device, **opts)
    names = [p.name for p in make_policies(env, agent_path, device)]
    plant_cfg = env.unwrapped.config.plant
    plant_seed = env.unwrapped.config.plant_seed
    env.close()
    if policies:
        want = [p.strip() for p in policies.split(",") if p.strip()]
        bad = [p for p in want if p not in names]
        if bad:
            raise RLError(f"unknown policy {bad[0]!r} (available: {', '.join(names)})")
        names = [n for n in names if n in want]
    workers = workers or len(os.sched_getaffinity(0))
    make_env = functools.partial(ViewpointEnv, src, device=device, **opts)
    make_pols = functools.partial(make_policies, agent_path=agent_path, device=device)
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(names) * episodes, unit="episode", dynamic_ncols=True)
    results = ev.evaluate(make_env, make_pols, names, episodes, seed, workers,
                          progress=(lambda r: bar.update(1)) if bar else None,
                          plant_base=VALID_PLANT_BASE if plants == "validation" else EVAL_PLANT_BASE)
    if bar:
        bar.close()
    rows = ev.summarize(results, names)
    meta = {"agent": agent_path, "oracle": src, "episodes": episodes, "plants": plants, "seed": seed, "env": opts,
            "headline": ev.headline(rows, results)}
    ev.write_results(out, results, rows, meta)
    ev.plot_bars(rows, out)

    def plant_for(pid):
        return generate_plant(plant_cfg, plant_rng(plant_seed, pid), pid)

    for n in names:
        if trajectories > 0:
            ev.plot_trajectories(results, n, Path(out) / f"trajectories_{n}.png", plant_for, trajectories)
    click.echo(ev.summary_table(rows))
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
    from . import evaluate as ev

    results = ev.merge_evals(folders)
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
    rows = [ev.paired_first_reward(results, policy, o) for o in others]
    click.echo(ev.paired_table(rows))
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(str(out) + ".tmp")
        tmp.write_text(json.dumps({"folders": list(folders), "policy": policy, "comparisons": rows}, indent=2))
        tmp.replace(out)


if __name__ == "__main__":  # pragma: no cover
    main()
