"""Agent checkpoints: one file per agent (``agent.pt``, ``best.pt``, ``checkpoints/agent-STEP.pt``).

A checkpoint holds the format tag, the DDPG configuration, the observation's shape, the environment
options it was trained with, the networks and optimisers, and ``extra``: the run's counters and its
log's state (``runlog.RunLog.state_dict``), so a run resumes from the checkpoint alone. Files are
written atomically (``berrydata.atomic``) and read with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

from dataclasses import MISSING, asdict, fields
from pathlib import Path

import torch

from berrydata.atomic import atomic_open

from .agent import Agent
from .config import DDPGConfig
from .errors import RLError

__all__ = ["AGENT_FORMAT", "CheckpointError", "save_agent", "load_agent", "env_key", "check_resumable"]

AGENT_FORMAT = "berryrl-agent-1"


class CheckpointError(RLError):
    """A missing, foreign, corrupt or incompatible agent checkpoint."""


def save_agent(path, agent, env_options: dict, extra: dict | None = None) -> None:
    """Write ``agent`` (a ``berryrl.agent.Agent``) with its environment options and ``extra`` to ``path``."""
    with atomic_open(path) as f:
        torch.save({"format": AGENT_FORMAT, "config": asdict(agent.cfg), "image_shape": list(agent.image_shape),
                    "joints_dim": agent.joints_dim, "env": env_options, "state": agent.state_dict(),
                    "extra": extra or {}}, f)


def load_agent(path, device="cpu"):
    """(agent, checkpoint dict). Foreign, corrupt or truncated files raise CheckpointError."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"agent checkpoint {path} does not exist")
    try:
        c = torch.load(path, map_location=device, weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unreadable file is the same one-line error
        raise CheckpointError(f"{path} is not a readable berryrl agent checkpoint ({type(e).__name__})") from None
    if not isinstance(c, dict) or c.get("format") != AGENT_FORMAT:
        raise CheckpointError(f"{path} is not a berryrl agent checkpoint (format {AGENT_FORMAT!r} expected)")
    agent = Agent(DDPGConfig(**c["config"]), tuple(c["image_shape"]), c["joints_dim"], device)
    agent.load_state_dict(c["state"])
    return agent, c


def env_key(options: dict | None) -> dict:
    """Environment options as compared on resume: every EnvConfig option at its default unless given,
    so a run saved before an option existed (it had the default) compares equal."""
    from .env import EnvConfig

    return {**{f.name: f.default for f in fields(EnvConfig) if f.default is not MISSING}, **(options or {})}


def check_resumable(path, c: dict, cfg, env_options: dict | None, image_shape, joints_dim: int) -> None:
    """Raise CheckpointError unless checkpoint ``c`` (read from ``path``) was trained with DDPG config
    ``cfg``, these environment options and this observation shape, and holds its run's state."""
    for what, there, here in (("DDPG configuration", asdict(DDPGConfig(**c["config"])), asdict(cfg)),
                              ("environment", env_key(c.get("env")), env_key(env_options))):
        if there != here:
            diff = ", ".join(f"{k}: {there.get(k)!r} there, {here.get(k)!r} here"
                             for k in sorted(set(there) | set(here)) if there.get(k) != here.get(k))
            raise CheckpointError(f"{path} was trained with another {what} ({diff}); "
                                  "give the run's options again to resume it")
    if tuple(c["image_shape"]) != tuple(image_shape) or int(c["joints_dim"]) != joints_dim:
        raise CheckpointError(f"{path} expects observations {tuple(c['image_shape'])} + "
                              f"{c['joints_dim']} joints, the environment gives {tuple(image_shape)} + {joints_dim}")
    if "log" not in c.get("extra", {}):
        raise CheckpointError(f"{path} holds no run state to resume from (written by an older berryrl); "
                              "it can still be evaluated or trained from afresh")
