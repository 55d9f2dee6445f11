"""The paper's baselines and hybrid: their definitions, J-awareness and per-episode reset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from berrydata.camera import Workspace
from berryrl.env import ViewpointEnv
from berryrl.policies import (
    PHI_STAR,
    DownwardPolicy,
    FrozenDetectorPolicy,
    HybridPolicy,
    InBoundsRandomPolicy,
    ProportionalPolicy,
    RandomPolicy,
    baselines,
    in_bounds,
)

WS = Workspace()


def _info(theta=0.0, phi=0.5, boxes=(), scores=()):
    return {"theta": theta, "phi": phi, "ripe_boxes": np.array(boxes, np.float32).reshape(-1, 4),
            "ripe_scores": np.array(scores, np.float32)}


def test_in_bounds_flips_only_the_leaving_component():
    a = in_bounds([0.5, -1.0], 0.0, 0.02, WS, 0.05)
    assert a.tolist() == [0.5, 1.0]
    ws = Workspace(theta_min=-1.0, theta_max=1.0, phi_min=0.0, phi_max=1.2)
    a = in_bounds([1.0, 1.0], 0.99, 1.19, ws, 0.05)
    assert a.tolist() == [-1.0, -1.0]
    assert in_bounds([1.0, 1.0], 0.0, 0.5, ws, 0.05).tolist() == [1.0, 1.0]


@pytest.mark.parametrize("ws", [Workspace(), Workspace(theta_min=-1.0, theta_max=-0.4, phi_min=0.05, phi_max=0.4)])
def test_random_in_bounds_never_leaves_J(ws):
    env = ViewpointEnv("truth", image_size=16, render_size=32, max_steps=150, workspace=ws, start=(-0.7, 0.1))
    pol = InBoundsRandomPolicy(ws, 0.05)
    obs, info = env.reset(seed=0)
    pol.reset(np.random.default_rng(0))
    for _ in range(150):
        obs, r, term, trunc, info = env.step(pol.act(obs, info))
        assert not term and ws.contains(info["theta"], info["phi"])
        if trunc:
            break
    env.close()


def test_random_policy_is_uniform_in_the_bound():
    pol = RandomPolicy()
    pol.reset(np.random.default_rng(1))
    a = np.array([pol.act({}, _info()) for _ in range(2000)])
    assert a.min() >= -1 and a.max() <= 1 and abs(a.mean()) < 0.05 and a.std() > 0.5


def test_downward_goes_down_then_random_and_resets_every_episode():
    pol = DownwardPolicy(WS, 0.05)
    pol.reset(np.random.default_rng(0))
    assert pol.act({}, _info(phi=0.1))[1] == 1.0
    pol.act({}, _info(phi=PHI_STAR + 0.01))
    assert pol.crossed
    # after crossing, back above phi* it stays random (the flag holds within an episode)
    assert any(pol.act({}, _info(phi=0.5))[1] != 1.0 for _ in range(10))
    pol.reset(np.random.default_rng(1))  # a new episode: the original forgot this reset
    assert not pol.crossed and pol.act({}, _info(phi=0.5))[1] == 1.0


def test_frozen_detector_stops_on_a_ripe_box():
    pol = FrozenDetectorPolicy(WS, 0.05)
    pol.reset(np.random.default_rng(0))
    assert pol.act({}, _info(boxes=[[0.1, 0.1, 0.2, 0.2]], scores=[0.55])).tolist() == [0.0, 0.0]
    assert pol.act({}, _info(phi=0.2, boxes=[[0.1, 0.1, 0.2, 0.2]], scores=[0.45]))[1] == 1.0  # below 0.5: pi3


def test_proportional_detector_moves_towards_the_best_box():
    pol = ProportionalPolicy(WS, 0.05)
    pol.reset(np.random.default_rng(0))
    a = pol.act({}, _info(boxes=[[0.7, 0.8, 0.9, 1.0], [0.0, 0.0, 0.1, 0.1]], scores=[0.9, 0.6]))
    assert a == pytest.approx([0.6, 0.8])  # centre (0.8, 0.9): right -> +theta, down -> +phi
    a = pol.act({}, _info(boxes=[[0.2, 0.45, 0.3, 0.55]], scores=[0.7]))
    assert a == pytest.approx([-0.5, 0.0])


class ConstantAgent:
    def __init__(self, a):
        self.a = np.array(a, float)

    def act(self, obs):
        return self.a


def test_hybrid_descends_then_follows_the_agent_in_bounds_and_resets():
    pol = HybridPolicy(ConstantAgent([0.3, -1.0]), WS, 0.05)
    pol.reset(np.random.default_rng(0))
    assert pol.act({}, _info(phi=0.3))[1] == 1.0
    assert pol.act({}, _info(phi=PHI_STAR)).tolist() == [0.3, -1.0]
    assert pol.act({}, _info(phi=0.5)).tolist() == [0.3, -1.0]  # crossed: the agent, even above phi*
    assert pol.act({}, _info(phi=0.02)).tolist() == [0.3, 1.0]  # the in-bounds flip
    pol.reset()
    assert not pol.crossed and pol.act({}, _info(phi=0.5))[1] == 1.0


def test_baselines_are_the_papers_five():
    assert [p.name for p in baselines()] == ["random", "random_in_bounds", "downward", "frozen_detector",
                                             "proportional_detector"]
    assert math.isclose(PHI_STAR, math.pi / 4)
