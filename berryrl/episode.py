"""One episode: the one record of berryrl, and the one rule for "the first reward".

A step is *rewarded* when it earned R_detect: the oracle's ripe confidence reached P_thresh on a move
that stayed in J. The environment says so in ``info["rewarded"]``; nothing else in berryrl decides it
(not the reward's sign or value, which the reward options may change). An episode's ``first_reward`` is
the 1-based step of its first rewarded step, -1 if none: the paper's "timesteps until the first
reward". Rollouts (``env.rollout``), the training log (``runlog``), demonstrations and the evaluation
all build their ``Episode`` with ``start`` and ``step``.

``views`` counts the oracle's verdicts against the truth's on every view the episode visits (the start
view and each move that stayed in J): (both reward, only the oracle, only the truth, neither), from
``info["detected"]`` and ``info["truth_detected"]``. With a detector as the oracle this is its reward
operating point where the policy actually looks: false rewards and missed rewards.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Episode", "rewarded"]


def rewarded(info: dict) -> bool:
    """Whether the step that returned ``info`` earned R_detect."""
    return bool(info["rewarded"])


@dataclass
class Episode:
    policy: str = ""  # who acted (evaluation); "" in training
    episode: int = -1  # evaluation: episode k; training: the episode's number in the run (1-based)
    plant_id: int = -1
    ret: float = 0.0
    length: int = 0  # steps taken
    first_reward: int = -1  # step (1-based) of the first rewarded step, -1 if none
    terminated: bool = False  # left J (a time-limit truncation is not termination)
    # [(theta, phi, reward, rewarded)] per pose, the start pose first with (reward 0, False); None: not kept
    trajectory: list | None = field(default_factory=list)
    # views visited: [oracle and truth reward, only the oracle (false reward), only the truth (missed), neither]
    views: list = field(default_factory=lambda: [0, 0, 0, 0])

    def _view(self, info: dict) -> None:
        if "truth_detected" in info and not info.get("invalid", False):
            o, t = bool(info["detected"]), bool(info["truth_detected"])
            self.views[(0 if t else 1) if o else (2 if t else 3)] += 1

    def start(self, info: dict) -> "Episode":
        """Record the start pose from ``reset``'s info."""
        self.plant_id = int(info["plant_id"])
        self._view(info)
        if self.trajectory is not None:
            self.trajectory.append((float(info["theta"]), float(info["phi"]), 0.0, False))
        return self

    def step(self, reward: float, terminated: bool, info: dict) -> None:
        """Record one step from ``env.step``'s reward, termination and info."""
        self.length += 1
        self.ret += float(reward)
        hit = rewarded(info)
        if hit and self.first_reward < 0:
            self.first_reward = self.length
        self.terminated = self.terminated or bool(terminated)
        self._view(info)
        if self.trajectory is not None:
            self.trajectory.append((float(info["theta"]), float(info["phi"]), float(reward), hit))
