"""berryrl's one homes: the first-reward rule, defaults in one place, no global side effects."""

from __future__ import annotations

import inspect
from dataclasses import fields

import numpy as np
import pytest
import torch

from berryrl.env import EnvConfig, ViewpointEnv, rollout
from berryrl.errors import RLError
from tests.test_rl_env import SMALL, ScriptedOracle


@pytest.mark.parametrize("rewards", [{}, {"r_detect": 0.5, "r_exist": 0.5}, {"r_detect": -0.2, "r_exist": -1.0}])
def test_the_first_reward_is_the_first_rewarded_step_whatever_the_reward_values(rewards):
    """Not r > 0, not r == r_detect: the step that earned R_detect (R_detect may equal R_exist, or be < 0)."""
    conf = [0.1, 0.3, 0.2, 0.8, 0.1, 0.9]  # reset sees 0.1; steps 1.. see 0.3, 0.2, 0.8: rewarded at step 3
    env = ViewpointEnv(ScriptedOracle(conf), **SMALL, **rewards)
    ep = rollout(env, lambda obs, info: np.array([0.2, 0.2], np.float32), 0, 7)
    env.close()
    assert ep.first_reward == 3 and ep.length == SMALL["max_steps"]
    assert [h for *_, h in ep.trajectory][:4] == [False, False, False, True]  # the start pose is never rewarded
    assert ep.trajectory[3][2] == EnvConfig(**rewards).r_detect


def test_a_move_out_of_j_is_not_rewarded_even_on_a_detected_view():
    env = ViewpointEnv(ScriptedOracle([0.9]), **SMALL)
    env.reset(seed=0, options={"plant_id": 3})
    term = False
    while not term:
        _, r, term, _, info = env.step(np.array([0.0, -1.0], np.float32))
    env.close()
    assert info["invalid"] and info["detected"] and not info["rewarded"] and r == env.config.r_invalid


def _cli_defaults(command) -> dict:
    return {p.name: p.default for p in command.params}


def test_cli_defaults_are_the_librarys():
    """berryrl train's options are generated from TrainConfig and EnvConfig (no default of their own);
    ddpg.train's keywords default to TrainConfig's; berryrl eval's to run_evaluation's."""
    from berrydata.options import default_of
    from berryrl.cli import main
    from berryrl.config import TrainConfig
    from berryrl.ddpg import train

    train_opts = _cli_defaults(main.commands["train"])
    config_fields = {f.name for f in fields(TrainConfig)} | {f.name for f in fields(EnvConfig)}
    own = {"detector", "oracle", "out", "resume", "quiet"}
    for name, default in train_opts.items():
        if name not in own:
            assert name in config_fields, f"--{name} has no config field"
            assert default is None, f"--{name} has a default of its own: {default!r}"
    sig = inspect.signature(train).parameters
    for name in ("checkpoint_every", "validate_episodes", "seed"):
        assert sig[name].default == default_of(TrainConfig, name), name
    from berryrl.evaluate import run_evaluation

    ev = _cli_defaults(main.commands["eval"])
    sig = inspect.signature(run_evaluation).parameters
    for name in ("episodes", "plants", "seed", "trajectories", "max_steps", "render_size"):
        assert ev[name] == sig[name].default, name


def test_building_an_agent_leaves_torchs_global_rng_alone():
    from berryrl.ddpg import Agent, preset

    torch.manual_seed(123)
    state = torch.get_rng_state()
    a = Agent(preset("modern"), (16, 16, 3), 3, seed=5)
    assert torch.equal(torch.get_rng_state(), state)
    b = Agent(preset("modern"), (16, 16, 3), 3, seed=5)
    assert all(torch.equal(x, y) for x, y in zip(a.actor.state_dict().values(), b.actor.state_dict().values()))


def test_library_training_refuses_demonstrations_it_would_ignore(tmp_path):
    from berryrl.ddpg import preset, train
    from berryrl.demos import Demonstration

    demo = Demonstration(0, 0, {"image": np.zeros((24, 24, 3), np.uint8), "joints": np.zeros(3, np.float32)})

    def make_env():
        return ViewpointEnv("truth", image_size=24, render_size=48, max_steps=4)

    with pytest.raises(RLError, match="demo_share"):
        train(make_env, preset("paper"), 4, tmp_path / "r", parallel=False, progress=False, demos=[demo])
    assert not (tmp_path / "r" / "agent.pt").exists()
