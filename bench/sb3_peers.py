"""stable-baselines3's TD3 and SAC as peers of berryrl's DDPG on ``berryrl/Viewpoint-v0`` (a benchmark,
not part of berryrl: stable-baselines3 is a test/bench extra, ``pip install 'berry[test]'``).

    python bench/sb3_peers.py train --algo td3|sac (--detector CKPT [--oracle-size S] | --oracle truth)
        [--max-minutes 8] [--steps 400000] [--warmup 2000] [--seed 0] [--buffer 100000] --out RUN
    python bench/sb3_peers.py eval RUN [--detector CKPT --oracle-size S | --oracle truth] [--plants test]
        [--episodes 100] [--first-plant 0] [--render-size S] [--workers 2] --out DIR

``train`` gives the peer what berryrl's default agent gets: the same environment (the preset berry's
observation, a 64 px image and the joints with the oracle's confidence; the same reward, oracle and
render size; training plants), the same random warm-up steps before learning (``--warmup``, the cpu
scale's 2000), and the same budget: ``--steps`` environment steps or ``--max-minutes`` of wall clock,
whichever ends first. The algorithms keep stable-baselines3's own defaults (``MultiInputPolicy``, its
NatureCNN image encoder, one gradient step per environment step; TD3 with Gaussian exploration noise
of 0.1, as its documentation's example), except the replay size (``--buffer``, 100 000 frames: two
64 px frames each, 2.5 GB). RUN gets ``model.zip`` (the last model: the protocol's checkpoint rule),
``monitor.csv`` (stable-baselines3's per-episode log), ``config.json`` (the algorithm, its settings,
the environment, and the run's fields, as a berryrl run's: what ``berryrl stats`` pools seeds by) and
``summary.json`` (steps taken, minutes).

``eval`` runs the peer deterministically on the plants of a protocol set exactly as ``berryrl eval``
runs an agent (``berryrl.evaluate.evaluate``: the same plants, seeds and episode length) and writes
an evaluation folder of the same files, its policy named ``agent``, so ``berryrl stats --row
td3=DIR,...`` and ``berryrl compare`` read it.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ALGOS = ("td3", "sac")


def _env_options(image_size: int | None, render_size: int | None, oracle_size: int | None, max_steps: int | None) -> dict:
    """The preset berry's environment (berryrl train's, field for field), with the sizes given."""
    from berryrl.config import TrainConfig
    from berryrl.env import option_dict

    given = {"image_size": image_size, "render_size": render_size, "oracle_size": oracle_size, "max_steps": max_steps}
    return option_dict(TrainConfig(out="", preset="berry").env(given))


def _oracle(a) -> str:
    if bool(a.detector) == bool(a.oracle):
        sys.exit("give --detector CKPT or --oracle truth")
    return a.detector or "truth"


def train(a) -> dict:
    import numpy as np
    import torch
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.noise import NormalActionNoise

    from berryrl.env import ViewpointEnv

    out = Path(a.out)
    if out.exists() and any(out.iterdir()):
        sys.exit(f"{out} is not empty")
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(a.seed)
    oracle = _oracle(a)
    opts = _env_options(a.image_size, a.render_size, a.oracle_size, a.max_steps)
    env = Monitor(ViewpointEnv(oracle, **opts), str(out / "monitor.csv"))
    env.reset(seed=a.seed)
    kw = dict(buffer_size=a.buffer, learning_starts=a.warmup, seed=a.seed, verbose=0, device="auto")
    if a.algo == "td3":
        kw["action_noise"] = NormalActionNoise(np.zeros(2), 0.1 * np.ones(2))
        model = TD3("MultiInputPolicy", env, **kw)
    else:
        model = SAC("MultiInputPolicy", env, **kw)
    # a logger that writes nowhere: the library's default makes an empty SB3-<time> folder in the system's
    # temporary directory every run (monitor.csv and summary.json are this run's logs)
    model.set_logger(Logger(folder=None, output_formats=[]))
    settings = {k: getattr(model, k) for k in ("learning_rate", "buffer_size", "learning_starts", "batch_size", "tau",
                                               "gamma", "gradient_steps") if hasattr(model, k)}
    settings["train_freq"] = list(model.train_freq)
    deadline = time.monotonic() + 60 * a.max_minutes if a.max_minutes else float("inf")

    class Deadline(BaseCallback):
        def _on_step(self) -> bool:
            return time.monotonic() < deadline

    run = {"algo": a.algo, "steps": a.steps, "max_minutes": a.max_minutes, "warmup": a.warmup, "buffer": a.buffer,
           "seed": a.seed, "out": str(out), "oracle": "truth" if oracle == "truth" else "detector"}
    import stable_baselines3

    (out / "config.json").write_text(json.dumps({
        "preset": f"sb3-{a.algo}", "ddpg": {"library": f"stable-baselines3 {stable_baselines3.__version__}",
                                             "algo": a.algo, **settings},
        "env": opts, "train": run}, indent=2, default=str))
    t0 = time.monotonic()
    model.learn(total_timesteps=a.steps, callback=Deadline())
    minutes = (time.monotonic() - t0) / 60
    model.save(out / "model.zip")
    summary = {"steps": int(model.num_timesteps), "minutes": minutes, "episodes": len(env.get_episode_rewards()),
               "steps_per_s": model.num_timesteps / max(60 * minutes, 1e-9)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    env.close()
    return summary


class SB3Policy:
    """A stable-baselines3 model as a berryrl policy (deterministic), named ``agent``."""

    name = "agent"

    def __init__(self, path: str):
        from stable_baselines3 import SAC, TD3

        algo = json.loads((Path(path).parent / "config.json").read_text())["ddpg"]["algo"]
        self.model = {"td3": TD3, "sac": SAC}[algo].load(path, device="cpu")

    def reset(self, rng=None) -> None:
        pass

    def act(self, obs, info):
        return self.model.predict(obs, deterministic=True)[0]


def _policies(env, path: str):
    return [SB3Policy(path)]


def evaluate(a) -> list[dict]:
    from berryrl import report, stats
    from berryrl.env import ViewpointEnv, evaluation_options
    from berryrl.evaluate import PLANTS, _agent_run, evaluate as run_episodes
    from berryrl.protocol import plant_range

    run = Path(a.run)
    model = run / "model.zip"
    cfg = json.loads((run / "config.json").read_text())
    oracle = _oracle(a)
    opts = dict(cfg["env"])
    for k, v in (("render_size", a.render_size), ("oracle_size", a.oracle_size)):
        if v:
            opts[k] = v
    opts = evaluation_options(opts, a.max_steps)
    opts["split"] = "eval"
    ids = plant_range(a.plants, a.episodes, a.first_plant)
    make_env = functools.partial(ViewpointEnv, oracle, **opts)
    results = run_episodes(make_env, functools.partial(_policies, path=str(model)), ["agent"], a.episodes, a.seed,
                           a.workers, None, PLANTS[a.plants], a.first_plant)
    rows = stats.summarize(results, ["agent"])
    digest = {} if oracle == "truth" else {"oracle_sha256": report.file_sha256(oracle)}
    meta = {"agent": str(model), **_agent_run(model), "oracle": oracle, **digest, "episodes": a.episodes,
            "plants": a.plants, "first_plant": a.first_plant, "plant_ids": [ids.start, ids.stop - 1], "seed": a.seed,
            "env": opts, "headline": {}}
    report.write_results(a.out, results, rows, meta)
    return rows


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("--algo", choices=ALGOS, required=True)
    e = sub.add_parser("eval")
    e.add_argument("run")
    for q in (t, e):
        q.add_argument("--detector")
        q.add_argument("--oracle", choices=["truth"])
        q.add_argument("--oracle-size", type=int)
        q.add_argument("--render-size", type=int)
        q.add_argument("--out", required=True)
    t.add_argument("--image-size", type=int)
    t.add_argument("--max-steps", type=int, help="Training episode length [default: 100].")
    t.add_argument("--steps", type=int, default=400_000)
    t.add_argument("--max-minutes", type=float, default=8.0)
    t.add_argument("--warmup", type=int, default=2000)
    t.add_argument("--buffer", type=int, default=100_000)
    t.add_argument("--seed", type=int, default=0)
    e.add_argument("--plants", default="test", choices=["validation", "test", "evaluation"])
    e.add_argument("--episodes", type=int, default=100)
    e.add_argument("--first-plant", type=int, default=0)
    e.add_argument("--max-steps", type=int, default=100)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    if a.cmd == "train":
        print(json.dumps(train(a), indent=2))
    else:
        from berryrl.report import summary_table

        print(summary_table(evaluate(a)))


if __name__ == "__main__":
    main()
