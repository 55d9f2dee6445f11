"""The paper's baselines π1-π5 and its hybrid policy, as policies over the environment.

A policy answers ``act(obs, info) -> action`` in the environment's normalised units ((Δθ, Δφ) in
[-1, 1], times the action bound b = 0.05 rad), and ``reset(rng)`` at the start of every episode
(each policy's per-episode state lives there: the original never reset its "crossed φ*" flag).
``info`` is the environment's info dict: the pose and the oracle's ripe boxes and scores.

=====  =========================  =========================================================================
π1     ``RandomPolicy``           uniform in [-b, b]^2
π2     ``InBoundsRandomPolicy``   π1, with the sign of any component flipped that would leave J
π3     ``DownwardPolicy``         (U(-b, b), +b) until φ >= φ* = π/4, then π2
π4     ``FrozenDetectorPolicy``   zero action while a ripe box is detected at confidence >= 0.5, else π3
π5     ``ProportionalPolicy``     Δθ = b (cx - W/2)/(W/2), Δφ = b (cy - H/2)/(H/2) towards the most
                                  confident ripe box (>= 0.5; image right = +θ, image down = +φ), else π3
hybrid ``HybridPolicy``           downward (as π3) until φ >= φ*, then the learned policy, in-bounds flipped
=====  =========================  =========================================================================
"""

from __future__ import annotations

import math

import numpy as np

from berrydata.camera import Workspace

from .env import wrap_angle

__all__ = ["Policy", "RandomPolicy", "InBoundsRandomPolicy", "DownwardPolicy", "FrozenDetectorPolicy",
           "ProportionalPolicy", "HybridPolicy", "AgentPolicy", "in_bounds", "baselines", "PHI_STAR"]

PHI_STAR = math.pi / 4  # the paper's downward target φ*
DETECT_CONF = 0.5  # π4 / π5: a ripe box counts at this confidence (the paper's)


def in_bounds(action: np.ndarray, theta: float, phi: float, workspace: Workspace, bound: float) -> np.ndarray:
    """Flip the sign of each component of ``action`` (normalised units) whose move alone would leave J."""
    a = np.array(action, dtype=np.float64).reshape(2)
    t_new = theta + a[0] * bound
    if workspace.full_circle:
        t_new = wrap_angle(t_new)
    if not workspace.contains(t_new, phi):
        a[0] = -a[0]
    if not workspace.contains(theta, phi + a[1] * bound):
        a[1] = -a[1]
    return a


class Policy:
    name = "policy"

    def __init__(self, workspace: Workspace | None = None, bound: float = 0.05):
        self.workspace = workspace or Workspace()
        self.bound = bound
        self.rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Start of an episode: forget the last episode's state."""
        if rng is not None:
            self.rng = rng

    def act(self, obs: dict, info: dict) -> np.ndarray:
        raise NotImplementedError


class RandomPolicy(Policy):
    """π1."""

    name = "random"

    def act(self, obs, info):
        return self.rng.uniform(-1.0, 1.0, 2)


class InBoundsRandomPolicy(Policy):
    """π2."""

    name = "random_in_bounds"

    def act(self, obs, info):
        return in_bounds(self.rng.uniform(-1.0, 1.0, 2), info["theta"], info["phi"], self.workspace, self.bound)


class _DescendFirst:
    """Straight down, (U(-1, 1), +1), until φ >= φ* is first reached in the episode; the "crossed"
    flag is reset every episode. ``after(obs, info)`` acts from then on; every action is in-bounds flipped."""

    def reset(self, rng=None):
        super().reset(rng)
        self.crossed = False

    def act(self, obs, info):
        if not self.crossed and info["phi"] >= PHI_STAR:
            self.crossed = True
        a = self.after(obs, info) if self.crossed else np.array([self.rng.uniform(-1.0, 1.0), 1.0])
        return in_bounds(a, info["theta"], info["phi"], self.workspace, self.bound)


class DownwardPolicy(_DescendFirst, Policy):
    """π3: straight down to φ*, then π2."""

    name = "downward"

    def after(self, obs, info):
        return self.rng.uniform(-1.0, 1.0, 2)  # π2 (the flip is applied by act)


def _best_box(info, conf=DETECT_CONF):
    s = np.asarray(info["ripe_scores"])
    if s.size == 0 or s.max() < conf:
        return None
    return np.asarray(info["ripe_boxes"])[int(s.argmax())]


class FrozenDetectorPolicy(DownwardPolicy):
    """π4: stay still while a ripe berry is detected, else π3."""

    name = "frozen_detector"

    def act(self, obs, info):
        if _best_box(info) is not None:
            return np.zeros(2)
        return super().act(obs, info)


class ProportionalPolicy(DownwardPolicy):
    """π5: move so that the most confident ripe box comes to the image centre, else π3."""

    name = "proportional_detector"

    def act(self, obs, info):
        b = _best_box(info)
        if b is not None:
            cx, cy = (b[0] + b[2]) / 2, (b[1] + b[3]) / 2  # [0, 1] image units
            return np.clip(np.array([(cx - 0.5) / 0.5, (cy - 0.5) / 0.5]), -1.0, 1.0)
        return super().act(obs, info)


class AgentPolicy(Policy):
    """A learned actor (``berryrl.ddpg.Agent``), deterministic."""

    name = "agent"

    def __init__(self, agent, workspace=None, bound=0.05):
        super().__init__(workspace, bound)
        self.agent = agent

    def act(self, obs, info):
        return self.agent.act(obs)


class HybridPolicy(_DescendFirst, AgentPolicy):
    """Downward to φ*, then the learned policy, both with the in-bounds flip."""

    name = "hybrid"

    def after(self, obs, info):
        return self.agent.act(obs)


def baselines(workspace: Workspace | None = None, bound: float = 0.05) -> list[Policy]:
    """π1 ... π5 in the paper's order."""
    return [cls(workspace, bound) for cls in (RandomPolicy, InBoundsRandomPolicy, DownwardPolicy,
                                               FrozenDetectorPolicy, ProportionalPolicy)]
