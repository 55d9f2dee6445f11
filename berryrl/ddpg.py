"""A light DDPG for the viewpoint environment, readable top to bottom (after CleanRL's ddpg_continuous_action).

1. ``DDPGConfig``: every hyperparameter, with two presets:

   * ``paper``: Sather & Zhang / Lillicrap et al. Actor and critic each have five 3x3, 32-filter,
     stride-2 convolutions and two 200-unit fully connected layers; the critic takes the action at its
     first fully connected layer; linear Q output; Lillicrap initialisation (fan-in uniform, last layer
     U(+-3e-4)); Adam 1e-4 (actor) / 1e-3 (critic) with the critic's L2 weight decay 1e-2 (the original
     forgot to add it: fixed); tau 1e-3; batch 16; gamma 0.99; OU noise theta 0.15, sigma 0.2, dt = 1
     (the original's dt = 0.01 made its noise almost nil); 10k random warm-up steps; one update per
     environment step (the original's depended on wall-clock time: fixed).
   * ``modern``: what the field learned since, each departure named where it acts:
     [random-shift] image augmentation (DrQ, Kostrikov et al. 2020; pad = size/32 px),
     [n-step] 3-step returns (Rainbow / DrQ-v2), [clipped-double-Q] two Q heads and the minimum in the
     target, with [target-smoothing] clipped noise on the target action (TD3, Fujimoto et al. 2018),
     [decaying-noise] Gaussian exploration noise decaying linearly (DrQ-v2), tau 0.01, batch 32,
     [shared-encoder] the actor reads the critic's convolutional features, detached, instead of
     training its own (DrQ-v2; 2.7x cheaper updates on a CPU), no critic weight decay, 2k warm-up steps.

   Either, optionally: [demonstrations] a share ``demo_share`` of every batch comes from a second,
   fixed replay of planner demonstrations (``berryrl.demos``: the shortest way to a first reward on
   training plants), which the critic learns from like any transition (DDPGfD, Vecerik et al. 2017);
   [behaviour-cloning] with ``bc_weight`` > 0 the actor is also pulled towards the demonstrated
   actions, where the critic rates them above its own (the Q-filter of Nair et al. 2018).

   Both: images are scaled to [0, 1] (the original fed raw 0-255 values); time-limit truncation is
   bootstrapped, termination (a move out of J) is not (the original treated both as terminal).

2. ``Replay``: in memory, each uint8 frame stored once (a transition holds the ids of its two frames,
   so consecutive transitions share theirs; frame stacks are rebuilt from a per-frame "previous frame"
   link). ``bytes_per_transition`` reports its cost.
3. ``Actor``, ``Critic``; ``Agent`` holds them, their targets and optimisers: ``act``, ``update``,
   ``td_error``, ``state_dict``.
4. ``train``: the loop. ``parallel=True`` runs the policy in an actor process (its own environment and
   a copy of the actor, refreshed from shared memory) while this process learns, as the paper did; the
   ratio of updates to environment steps is still exact: the actor may run at most ``max_lag`` steps
   ahead of the updates owed for its steps. ``parallel=False`` is one deterministic process.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing as mp
import os
import queue as queue_mod
import time
from dataclasses import MISSING, asdict, dataclass, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from .errors import RLError

__all__ = ["DDPGConfig", "PRESETS", "preset", "Replay", "Actor", "Critic", "Agent", "OUNoise", "GaussianNoise",
           "train", "validate", "save_agent", "load_agent", "AGENT_FORMAT"]

AGENT_FORMAT = "berryrl-agent-1"


# ---------------------------------------------------------------------------------------------------
# 1. configuration
# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DDPGConfig:
    preset: str = "paper"
    lr_actor: float = 1e-4
    lr_critic: float = 1e-3
    critic_l2: float = 1e-2  # Lillicrap's L2 weight decay on the critic
    tau: float = 1e-3
    gamma: float = 0.99
    batch: int = 16
    buffer: int = 100_000  # transitions
    warmup: int = 10_000  # uniform random actions before learning starts
    updates_per_step: float = 1.0
    hidden: int = 200
    filters: int = 32
    convs: int = 5
    noise: str = "ou"  # "ou" or "gaussian"
    ou_theta: float = 0.15
    ou_sigma: float = 0.2
    ou_dt: float = 1.0
    noise_sigma: float = 0.2  # gaussian: start
    noise_sigma_end: float = 0.2  # gaussian: end of the linear decay
    noise_decay_steps: int = 1  # steps over which the gaussian sigma decays
    n_step: int = 1
    double_q: bool = False
    target_noise: float = 0.0  # std of the target-policy smoothing noise (0: off)
    target_noise_clip: float = 0.5
    augment: bool = False  # random shift
    shared_encoder: bool = False  # the actor reads the critic's (detached) conv features
    pre_tanh_l2: float = 0.0  # [pre-tanh-L2] weight of mean(pre-activation^2) in the actor's loss (0: off)
    demo_share: float = 0.0  # [demonstrations] share of each batch drawn from planner demonstrations (0: off)
    bc_weight: float = 0.0  # [behaviour-cloning] weight of the Q-filtered BC term on them, relative to mean |Q|
    max_lag: int = 32  # parallel: how many steps the actor may run ahead of the updates owed

    def __post_init__(self):
        for name in ("lr_actor", "lr_critic", "tau", "gamma"):
            v = getattr(self, name)
            if not (0 < v <= 1):
                raise RLError(f"ddpg.{name} must be in (0, 1], got {v!r}")
        for name in ("batch", "buffer", "hidden", "filters", "convs", "n_step", "noise_decay_steps", "max_lag"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise RLError(f"ddpg.{name} must be an integer >= 1, got {v!r}")
        if not (isinstance(self.warmup, int) and self.warmup >= 0):
            raise RLError(f"ddpg.warmup must be an integer >= 0, got {self.warmup!r}")
        if not self.updates_per_step > 0:
            raise RLError(f"ddpg.updates_per_step must be > 0, got {self.updates_per_step!r}")
        if not (isinstance(self.pre_tanh_l2, (int, float)) and self.pre_tanh_l2 >= 0):
            raise RLError(f"ddpg.pre_tanh_l2 must be >= 0, got {self.pre_tanh_l2!r}")
        if not (isinstance(self.demo_share, (int, float)) and 0 <= self.demo_share < 1):
            raise RLError(f"ddpg.demo_share must be in [0, 1), got {self.demo_share!r}")
        if not (isinstance(self.bc_weight, (int, float)) and self.bc_weight >= 0):
            raise RLError(f"ddpg.bc_weight must be >= 0, got {self.bc_weight!r}")
        if self.noise not in ("ou", "gaussian"):
            raise RLError(f"ddpg.noise must be 'ou' or 'gaussian', got {self.noise!r}")


PRESETS = {
    "paper": DDPGConfig(),
    "modern": DDPGConfig(
        preset="modern", critic_l2=0.0, tau=0.01, batch=32, warmup=2_000,
        noise="gaussian", noise_sigma=0.5, noise_sigma_end=0.1, noise_decay_steps=20_000,  # [decaying-noise]
        n_step=3,  # [n-step]
        double_q=True, target_noise=0.2,  # [clipped-double-Q], [target-smoothing]
        augment=True,  # [random-shift]
        shared_encoder=True,  # [shared-encoder]
    ),
}


def preset(name: str, **overrides) -> DDPGConfig:
    if name not in PRESETS:
        raise RLError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    known = {f.name for f in fields(DDPGConfig)}
    bad = sorted(set(overrides) - known)
    if bad:
        raise RLError(f"unknown DDPG option(s): {', '.join(bad)}")
    return replace(PRESETS[name], **{k: v for k, v in overrides.items() if v is not None})


# ---------------------------------------------------------------------------------------------------
# 2. replay: uint8 frames stored once
# ---------------------------------------------------------------------------------------------------
class Replay:
    """Transitions of one stream of episodes. Frames (H, W, 3) uint8 and joints are stored per frame;
    a transition stores (obs frame id, action, reward, next frame id, terminated, truncated).

    ``start_episode(obs)`` then ``add(action, reward, next_obs, terminated, truncated)`` per step.
    Observations with a k-frame stack (H, W, 3k) store their newest frame only.
    """

    def __init__(self, capacity: int, frame_shape: tuple[int, int, int], joints_dim: int, frame_stack: int = 1,
                 seed: int = 0, frame_capacity: int | None = None):
        h, w, c = frame_shape
        self.k = frame_stack
        self.capacity = int(capacity)
        # frames: one more per episode than transitions (room for episodes of >= 4 steps on average)
        self.fcap = frame_capacity or self.capacity + self.capacity // 4 + 2 * frame_stack + 8
        self.frames = np.zeros((self.fcap, h, w, 3), np.uint8)
        self.joints = np.zeros((self.fcap, joints_dim), np.float32)
        self.prev = np.zeros(self.fcap, np.int64)  # abs id of the frame before (itself at an episode start)
        self.obs_id = np.zeros(self.capacity, np.int64)
        self.next_id = np.zeros(self.capacity, np.int64)
        self.action = np.zeros((self.capacity, 2), np.float32)
        self.reward = np.zeros(self.capacity, np.float32)
        self.term = np.zeros(self.capacity, bool)
        self.trunc = np.zeros(self.capacity, bool)
        self.episode = np.zeros(self.capacity, np.int64)
        self.n_frames = 0  # frames ever written
        self.n = 0  # transitions ever written
        self.n_episodes = 0
        self._cur = -1
        self.rng = np.random.default_rng(seed)

    @property
    def size(self) -> int:
        return min(self.n, self.capacity)

    @property
    def bytes_per_transition(self) -> float:
        frame = self.frames[0].nbytes + self.joints[0].nbytes + self.prev[0].nbytes
        trans = (self.obs_id.itemsize * 2 + self.action[0].nbytes + self.reward.itemsize + 2 + self.episode.itemsize)
        return trans + frame * self.fcap / self.capacity

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.frames, self.joints, self.prev, self.obs_id, self.next_id, self.action,
                                      self.reward, self.term, self.trunc, self.episode))

    def _put_frame(self, obs: dict, prev: int | None) -> int:
        fid = self.n_frames
        s = fid % self.fcap
        img = obs["image"]
        self.frames[s] = img[..., -3:]
        self.joints[s] = obs["joints"]
        self.prev[s] = fid if prev is None else prev
        self.n_frames += 1
        return fid

    def start_episode(self, obs: dict) -> None:
        self._cur = self._put_frame(obs, None)
        self.n_episodes += 1

    def add(self, action, reward: float, next_obs: dict, terminated: bool, truncated: bool) -> None:
        if self._cur < 0:
            raise RuntimeError("start_episode() first")
        nxt = self._put_frame(next_obs, self._cur)
        i = self.n % self.capacity
        self.obs_id[i], self.next_id[i] = self._cur, nxt
        self.action[i] = action
        self.reward[i] = reward
        self.term[i], self.trunc[i] = terminated, truncated
        self.episode[i] = self.n_episodes
        self.n += 1
        self._cur = nxt

    def _valid(self, idx: np.ndarray) -> np.ndarray:
        oldest = self.n_frames - self.fcap
        return self.obs_id[idx] - (self.k - 1) >= oldest

    def _stack(self, fids: np.ndarray) -> np.ndarray:
        """(B,) abs frame ids -> (B, H, W, 3k) with the newest frame last."""
        ids = [fids]
        for _ in range(self.k - 1):
            ids.append(self.prev[ids[-1] % self.fcap])
        ids = ids[::-1]
        return np.concatenate([self.frames[i % self.fcap] for i in ids], axis=-1)

    def sample(self, batch: int, n_step: int = 1, gamma: float = 0.99) -> dict:
        """A batch with n-step returns: obs, action, ret, next_obs, discount (gamma^m, 0 after termination)."""
        if self.size == 0:
            raise RuntimeError("the replay is empty")
        lo = self.n - self.size
        idx = np.empty(0, np.int64)
        while idx.size < batch:
            cand = self.rng.integers(lo, self.n, size=2 * batch)
            cand = cand[self._valid(cand % self.capacity)]
            idx = np.concatenate([idx, cand])[:batch]
        ret = np.zeros(batch, np.float32)
        disc = np.ones(batch, np.float32)
        last = idx.copy()
        alive = np.ones(batch, bool)  # still accumulating
        ep = self.episode[idx % self.capacity]
        for k in range(n_step):
            j = idx + k
            ok = alive & (j < self.n)
            if k > 0:
                ok &= self.episode[j % self.capacity] == ep
            jj = j % self.capacity
            ret[ok] += disc[ok] * self.reward[jj[ok]]
            disc[ok] *= gamma
            last[ok] = j[ok]
            ended = ok & (self.term[jj] | self.trunc[jj])
            disc[ok & self.term[jj]] = 0.0
            alive &= ok & ~ended
        li = last % self.capacity
        i0 = idx % self.capacity
        o, n = self.obs_id[i0], self.next_id[li]
        return {
            "image": self._stack(o), "joints": self.joints[o % self.fcap],
            "action": self.action[i0], "ret": ret, "discount": disc,
            "next_image": self._stack(n), "next_joints": self.joints[n % self.fcap],
        }


# ---------------------------------------------------------------------------------------------------
# 3. networks and the agent
# ---------------------------------------------------------------------------------------------------
def _fan_in_init(layer: nn.Module) -> None:
    """Lillicrap et al.: weights and biases U(-1/sqrt(fan_in), 1/sqrt(fan_in))."""
    fan_in = layer.weight[0].numel()
    bound = 1.0 / math.sqrt(fan_in)
    nn.init.uniform_(layer.weight, -bound, bound)
    nn.init.uniform_(layer.bias, -bound, bound)


class Encoder(nn.Module):
    """Five 3x3, 32-filter, stride-2 convolutions with ReLU: (B, 3k, S, S) in [0, 1] -> (B, F)."""

    def __init__(self, channels: int, size: int, filters: int = 32, convs: int = 5):
        super().__init__()
        layers, c = [], channels
        for _ in range(convs):
            layers += [nn.Conv2d(c, filters, 3, stride=2, padding=1), nn.ReLU()]
            c = filters
        self.net = nn.Sequential(*layers)
        for m in self.net:
            if isinstance(m, nn.Conv2d):
                _fan_in_init(m)
        s = size
        for _ in range(convs):
            s = (s + 1) // 2
        self.out_dim = filters * s * s

    def forward(self, x):
        return self.net(x).flatten(1)


class Actor(nn.Module):
    """conv features + joints -> FC 200 -> FC 200 -> tanh: (B, 2) in [-1, 1].

    ``encoder`` given: [shared-encoder] the actor uses that (critic's) encoder, its output detached,
    and does not own or train it."""

    def __init__(self, channels, size, joints_dim, hidden=200, filters=32, convs=5, encoder: "Encoder | None" = None):
        super().__init__()
        self.shared = encoder is not None
        self.enc = encoder if encoder is not None else Encoder(channels, size, filters, convs)
        self.fc1 = nn.Linear(self.enc.out_dim + joints_dim, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.out = nn.Linear(hidden, 2)
        _fan_in_init(self.fc1)
        _fan_in_init(self.fc2)
        nn.init.uniform_(self.out.weight, -3e-4, 3e-4)  # Lillicrap: 3e-4 for pixel inputs
        nn.init.uniform_(self.out.bias, -3e-4, 3e-4)

    def head_parameters(self):
        """The parameters the actor's optimiser trains."""
        return [p for n, p in self.named_parameters() if not (self.shared and n.startswith("enc."))]

    def pre_activation(self, img, joints, feat: torch.Tensor | None = None):
        """The output layer before the tanh: (B, 2)."""
        if feat is None:
            feat = self.enc(img)
        if self.shared:
            feat = feat.detach()
        h = torch.cat([feat, joints], 1)
        return self.out(F.relu(self.fc2(F.relu(self.fc1(h)))))

    def forward(self, img, joints, feat: torch.Tensor | None = None):
        return torch.tanh(self.pre_activation(img, joints, feat))


class Critic(nn.Module):
    """conv features + joints + action (at the first FC layer) -> FC 200 -> FC 200 -> linear Q.

    ``heads`` = 2 gives two Q heads over one encoder ([clipped-double-Q], as DrQ-v2)."""

    def __init__(self, channels, size, joints_dim, hidden=200, filters=32, convs=5, heads=1):
        super().__init__()
        self.enc = Encoder(channels, size, filters, convs)
        self.heads = nn.ModuleList()
        for _ in range(heads):
            fc1 = nn.Linear(self.enc.out_dim + joints_dim + 2, hidden)
            fc2 = nn.Linear(hidden, hidden)
            out = nn.Linear(hidden, 1)
            _fan_in_init(fc1)
            _fan_in_init(fc2)
            nn.init.uniform_(out.weight, -3e-4, 3e-4)
            nn.init.uniform_(out.bias, -3e-4, 3e-4)
            self.heads.append(nn.Sequential(fc1, nn.ReLU(), fc2, nn.ReLU(), out))

    def forward(self, img, joints, action, feat: torch.Tensor | None = None):
        h = torch.cat([self.enc(img) if feat is None else feat, joints, action], 1)
        return torch.cat([head(h) for head in self.heads], 1)  # (B, heads)


def random_shift(x: torch.Tensor, pad: int, gen: torch.Generator | None = None) -> torch.Tensor:
    """[random-shift] DrQ augmentation: replicate-pad by ``pad`` px and crop back at a random offset per image."""
    if pad <= 0:
        return x
    b, _, h, w = x.shape
    xp = F.pad(x, (pad, pad, pad, pad), mode="replicate")
    off = torch.randint(0, 2 * pad + 1, (b, 2), generator=gen)
    return torch.stack([xp[i, :, off[i, 0]:off[i, 0] + h, off[i, 1]:off[i, 1] + w] for i in range(b)])


class OUNoise:
    """Ornstein-Uhlenbeck noise x += theta (0 - x) dt + sigma sqrt(dt) N(0, 1); reset every episode."""

    def __init__(self, cfg: DDPGConfig, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng
        self.x = np.zeros(2)

    def reset(self):
        self.x = np.zeros(2)

    def __call__(self, step: int) -> np.ndarray:
        c = self.cfg
        self.x = self.x + c.ou_theta * (-self.x) * c.ou_dt + c.ou_sigma * math.sqrt(c.ou_dt) * self.rng.standard_normal(2)
        return self.x


class GaussianNoise:
    """[decaying-noise] N(0, sigma^2), sigma decaying linearly from noise_sigma to noise_sigma_end."""

    def __init__(self, cfg: DDPGConfig, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng

    def reset(self):
        pass

    def sigma(self, step: int) -> float:
        c = self.cfg
        f = min(1.0, step / c.noise_decay_steps)
        return c.noise_sigma + f * (c.noise_sigma_end - c.noise_sigma)

    def __call__(self, step: int) -> np.ndarray:
        return self.sigma(step) * self.rng.standard_normal(2)


def make_noise(cfg: DDPGConfig, rng: np.random.Generator):
    return OUNoise(cfg, rng) if cfg.noise == "ou" else GaussianNoise(cfg, rng)


def _to_tensor_images(img: np.ndarray, device) -> torch.Tensor:
    """(B, H, W, C) uint8 -> (B, C, H, W) float in [0, 1] (the original fed raw 0-255 values)."""
    return torch.from_numpy(np.ascontiguousarray(img)).to(device).permute(0, 3, 1, 2).float().div_(255.0)


class Agent:
    """Actor, critic, their targets and optimisers."""

    def __init__(self, cfg: DDPGConfig, image_shape: tuple[int, int, int], joints_dim: int, device="cpu",
                 seed: int = 0):
        self.cfg = cfg
        self.image_shape, self.joints_dim = tuple(image_shape), int(joints_dim)
        self.device = torch.device(device)
        torch.manual_seed(seed)
        s, _, c = image_shape
        heads = 2 if cfg.double_q else 1
        self.critic = Critic(c, s, joints_dim, cfg.hidden, cfg.filters, cfg.convs, heads).to(self.device)
        self.critic_target = Critic(c, s, joints_dim, cfg.hidden, cfg.filters, cfg.convs, heads).to(self.device)
        share = cfg.shared_encoder
        self.actor = Actor(c, s, joints_dim, cfg.hidden, cfg.filters, cfg.convs,
                           self.critic.enc if share else None).to(self.device)
        self.actor_target = Actor(c, s, joints_dim, cfg.hidden, cfg.filters, cfg.convs,
                                  self.critic_target.enc if share else None).to(self.device)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.actor_opt = torch.optim.Adam(self.actor.head_parameters(), lr=cfg.lr_actor)
        # coupled L2 (Adam's weight_decay adds critic_l2 * w to the gradient: an L2 penalty in the loss)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr_critic, weight_decay=cfg.critic_l2)
        # soft-updated pairs, each parameter once (a shared encoder belongs to the critic)
        self._soft = [(p, pt) for p, pt in zip(self.critic.parameters(), self.critic_target.parameters())]
        self._soft += [(p, pt) for p, pt in zip(self.actor.head_parameters(), self.actor_target.head_parameters())]
        self.gen = torch.Generator().manual_seed(seed)
        self.pad = max(1, s // 32) if cfg.augment else 0
        self.updates = 0

    # -- acting --------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: dict) -> np.ndarray:
        """Deterministic action (2,) in [-1, 1] for one observation."""
        img = _to_tensor_images(obs["image"][None], self.device)
        j = torch.from_numpy(np.asarray(obs["joints"], np.float32)[None]).to(self.device)
        return self.actor(img, j)[0].cpu().numpy().astype(np.float64)

    # -- learning ------------------------------------------------------------------------------
    def _tensors(self, b: dict):
        d = self.device
        img, nimg = _to_tensor_images(b["image"], d), _to_tensor_images(b["next_image"], d)
        if self.pad:
            img, nimg = random_shift(img, self.pad, self.gen).to(d), random_shift(nimg, self.pad, self.gen).to(d)
        t = {k: torch.from_numpy(np.asarray(b[k], np.float32)).to(d) for k in ("joints", "next_joints", "action", "ret", "discount")}
        return img, nimg, t

    def _target(self, nimg, t):
        with torch.no_grad():
            f2 = self.critic_target.enc(nimg)
            a2 = self.actor_target(nimg, t["next_joints"], feat=f2 if self.actor_target.shared else None)
            if self.cfg.target_noise > 0:  # [target-smoothing]
                eps = (torch.randn(a2.shape, generator=self.gen) * self.cfg.target_noise).clamp(
                    -self.cfg.target_noise_clip, self.cfg.target_noise_clip).to(a2.device)
                a2 = (a2 + eps).clamp(-1, 1)
            q2 = self.critic_target(nimg, t["next_joints"], a2, feat=f2).min(1).values  # [clipped-double-Q] when 2 heads
            return t["ret"] + t["discount"] * q2

    def td_error(self, batch: dict) -> float:
        """Mean |Q(s, a) - y| on a batch (no augmentation noise in the answer's meaning: as trained)."""
        img, nimg, t = self._tensors(batch)
        with torch.no_grad():
            y = self._target(nimg, t)
            q = self.critic(img, t["joints"], t["action"])
            return float((q - y[:, None]).abs().mean())

    def update(self, batch: dict) -> dict:
        img, nimg, t = self._tensors(batch)
        y = self._target(nimg, t)
        feat = self.critic.enc(img)
        q = self.critic(img, t["joints"], t["action"], feat=feat)
        critic_loss = F.mse_loss(q, y[:, None].expand_as(q)) * q.shape[1]
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        # The actor's loss: -Q(s, mu(s)). Its gradient reaches the actor only through the action, so the
        # critic's image features are reused, detached (exactly the same gradient, one encoder pass less).
        feat = feat.detach()
        pre = self.actor.pre_activation(img, t["joints"], feat=feat if self.actor.shared else None)
        actor_loss = -self.critic(img, t["joints"], torch.tanh(pre), feat=feat)[:, 0].mean()
        if self.cfg.bc_weight > 0 and "demo" in batch and batch["demo"].any():
            # [behaviour-cloning] on the batch's demonstration rows (Nair et al. 2018), each kept only
            # where the critic rates the demonstrated action above the actor's (their Q-filter), scaled
            # by mean |Q| so that bc_weight is free of the return's scale (TD3+BC, Fujimoto & Gu 2021)
            d = torch.from_numpy(np.asarray(batch["demo"], bool)).to(self.device)
            with torch.no_grad():
                keep = self.critic(img[d], t["joints"][d], t["action"][d], feat=feat[d])[:, 0] > \
                    self.critic(img[d], t["joints"][d], torch.tanh(pre[d]), feat=feat[d])[:, 0]
                scale = q[:, 0].detach().abs().mean()
            bc = ((torch.tanh(pre[d]) - t["action"][d]) ** 2).sum(1) * keep.float()
            actor_loss = actor_loss + self.cfg.bc_weight * scale * bc.sum() / max(int(d.sum()), 1)
        if self.cfg.pre_tanh_l2 > 0:
            # [pre-tanh-L2] (rlkit's policy_pre_activation_weight): a saturated tanh passes no gradient
            # from Q, so an actor pinned at a corner of the action box would stay there; the penalty
            # pulls the pre-activation back where Q's gradient reaches it
            actor_loss = actor_loss + self.cfg.pre_tanh_l2 * (pre ** 2).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        with torch.no_grad():
            for p, pt in self._soft:
                pt.lerp_(p, self.cfg.tau)
        self.updates += 1
        return {"critic_loss": float(critic_loss.detach()), "actor_loss": float(actor_loss.detach()),
                "q": float(q[:, 0].detach().mean())}

    # -- state ---------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, sd: dict) -> None:
        for k in ("actor", "critic", "actor_target", "critic_target"):
            getattr(self, k).load_state_dict(sd[k])
        self.actor_opt.load_state_dict(sd["actor_opt"])
        self.critic_opt.load_state_dict(sd["critic_opt"])
        self.updates = int(sd["updates"])


class CheckpointError(RLError):
    pass


def save_agent(path, agent: Agent, env_options: dict, extra: dict | None = None) -> None:
    """Atomic checkpoint: format tag, DDPG config, environment options, networks and optimisers."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": AGENT_FORMAT, "config": asdict(agent.cfg), "image_shape": list(agent.image_shape),
                "joints_dim": agent.joints_dim, "env": env_options, "state": agent.state_dict(),
                "extra": extra or {}}, tmp)
    os.replace(tmp, path)


def _env_key(options: dict | None) -> dict:
    """Environment options as compared on resume: every EnvConfig option at its default unless given,
    so a run saved before an option existed (it had the default) compares equal."""
    from .env import EnvConfig

    return {**{f.name: f.default for f in fields(EnvConfig) if f.default is not MISSING}, **(options or {})}


def load_agent(path, device="cpu") -> tuple[Agent, dict]:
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
    cfg = DDPGConfig(**c["config"])
    agent = Agent(cfg, tuple(c["image_shape"]), c["joints_dim"], device)
    agent.load_state_dict(c["state"])
    return agent, c


# ---------------------------------------------------------------------------------------------------
# 4. the training loop
# ---------------------------------------------------------------------------------------------------
@dataclass
class EpisodeLog:
    episode: int
    step: int  # environment steps at the end of the episode
    ret: float
    length: int
    first_reward: int  # step of the first +R_detect in the episode, -1 if none
    terminated: bool
    wall: float


def _run_episodes(env, actor_fn: Callable, noise, rng: np.random.Generator, step0: int, warmup: int,
                  seed: int, on_step: Callable, wait: Callable = lambda step: True, stop: Callable = lambda: False):
    """Roll episodes: ``on_step(kind, payload)`` receives ("start", obs), ("step", (a, r, next_obs, term,
    trunc)) and ("episode", (ret, length, first_reward, terminated)). Actions: uniform during the first
    ``warmup`` steps, then actor + noise, clipped to [-1, 1]."""
    step = step0
    obs, info = env.reset(seed=seed)
    while True:
        noise.reset()
        on_step("start", obs)
        ret, length, first, done = 0.0, 0, -1, False
        while not done:
            if not wait(step) or stop():
                return
            if step < warmup:
                a = rng.uniform(-1, 1, 2)
            else:
                a = np.clip(actor_fn(obs) + noise(step), -1, 1)
            obs, r, term, trunc, info = env.step(a)
            step += 1
            length += 1
            ret += r
            if info["detected"] and not info["invalid"] and first < 0:
                first = length
            on_step("step", (a.astype(np.float32), float(r), obs, bool(term), bool(trunc)))
            done = term or trunc
        on_step("episode", (ret, length, first, bool(term)))
        obs, info = env.reset()


def _actor_process(make_env, env_seed, cfg, actor_kwargs, shared, allowed, stop, q, step0, warmup, noise_seed):
    torch.set_num_threads(1)
    env = make_env()
    actor = Actor(**actor_kwargs)
    version = -1
    rng = np.random.default_rng(noise_seed)
    noise = make_noise(cfg, rng)

    def actor_fn(obs):
        nonlocal version
        if shared["version"].value != version:
            with shared["lock"]:
                actor.load_state_dict({k: v.clone() for k, v in shared["params"].items()})
                version = shared["version"].value
        with torch.no_grad():
            img = _to_tensor_images(obs["image"][None], "cpu")
            return actor(img, torch.from_numpy(obs["joints"][None]))[0].numpy().astype(np.float64)

    def wait(step):
        while step >= allowed.value:
            if stop.is_set():
                return False
            time.sleep(0.0005)
        return True

    def on_step(kind, payload):
        if kind == "start":
            payload = {"image": payload["image"][..., -3:].copy(), "joints": payload["joints"]}
        elif kind == "step":
            a, r, o, te, tr = payload
            payload = (a, r, {"image": o["image"][..., -3:].copy(), "joints": o["joints"]}, te, tr)
        q.put((kind, payload))

    try:
        _run_episodes(env, actor_fn, noise, rng, step0, warmup, env_seed, on_step, wait, stop.is_set)
    finally:
        env.close()
        q.put(("exit", None))


def _plot_returns(rows: list[EpisodeLog], path: Path, window: int = 20) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    if rows:
        steps = np.array([r.step for r in rows])
        rets = np.array([r.ret for r in rows])
        ax.plot(steps, rets, ".", ms=2, alpha=0.35, label="episode return")
        k = min(window, len(rets))
        ma = np.convolve(rets, np.ones(k) / k, mode="valid")
        ax.plot(steps[k - 1:], ma, "-", lw=2, label=f"moving average ({k} episodes)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("return")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def validate(env, agent: Agent, episodes: int, seed: int = 0) -> dict:
    """The deterministic actor on validation plants VALID_PLANT_BASE + k (never trained on, never used
    by the final evaluation): mean return, mean steps to the first reward, share without one."""
    from .env import VALID_PLANT_BASE, rollout

    eps = [rollout(env, lambda obs, info: agent.act(obs), seed + k, VALID_PLANT_BASE + k) for k in range(episodes)]
    rets, firsts = [e.ret for e in eps], [e.first_reward for e in eps]
    got = [f for f in firsts if f > 0]
    return {"mean_return": float(np.mean(rets)), "mean_steps_to_reward": float(np.mean(got)) if got else float("nan"),
            "share_without_reward": 1.0 - len(got) / episodes}


def train(make_env: Callable, cfg: DDPGConfig, steps: int, out, seed: int = 0, parallel: bool = True,
          device="cpu", resume: bool = False, checkpoint_every: int = 5000, env_options: dict | None = None,
          episodes_per_process: int = 300, progress: bool = True, max_minutes: float | None = None,
          validate_episodes: int = 5, keep_checkpoints: bool = False,
          make_validation_env: Callable | None = None, demos: list | None = None) -> dict:
    """Train for ``steps`` environment steps; the run folder ``out`` gets progress.csv, returns.png,
    agent.pt (latest, every ``checkpoint_every`` steps and at the end) and config.json; with
    ``validate_episodes`` > 0 each checkpoint is also run on that many validation plants
    (validation.csv) and the best by mean return is kept as best.pt. ``keep_checkpoints`` also keeps
    every checkpoint as checkpoints/agent-<step>.pt (for a later choice, e.g. bench/select_snapshot.py).
    Validation runs in ``make_validation_env()`` (default ``make_env``; the CLI gives it the paper's
    100-step episodes when training episodes are shorter). ``demos`` (``berryrl.demos.Demonstration``
    list) fill the fixed demonstration replay that ``cfg.demo_share`` of every batch is drawn from.

    ``make_env`` is a picklable zero-argument callable returning the environment. ``resume`` continues
    from ``out/agent.pt`` (networks, optimisers, counters; the replay, which is not saved, is refilled
    without updates by ``min(warmup, 2 batch)`` steps of uniform random actions, then learning resumes).
    ``max_minutes`` stops earlier, cleanly (checkpoint and logs written), after that much wall time.
    Returns a summary dict."""
    deadline = math.inf if max_minutes is None else time.monotonic() + 60.0 * max_minutes
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_env()
    obs_space = env.observation_space
    img_shape = obs_space["image"].shape
    joints_dim = obs_space["joints"].shape[0]
    k = img_shape[2] // 3
    env.close()
    agent = Agent(cfg, img_shape, joints_dim, device, seed)
    step0, episode0, rows, kept = 0, 0, [], []
    warmup = cfg.warmup
    if resume:
        if not (out / "agent.pt").exists():
            raise CheckpointError(f"nothing to resume: {out / 'agent.pt'} does not exist")
        agent, c = load_agent(out / "agent.pt", device)
        for what, there, here in (("DDPG configuration", asdict(DDPGConfig(**c["config"])), asdict(cfg)),
                                  ("environment", _env_key(c.get("env")), _env_key(env_options))):
            if there != here:
                diff = ", ".join(f"{k}: {there.get(k)!r} there, {here.get(k)!r} here"
                                 for k in sorted(set(there) | set(here)) if there.get(k) != here.get(k))
                raise CheckpointError(f"{out / 'agent.pt'} was trained with another {what} ({diff}); "
                                      "give the run's options again to resume it")
        if tuple(c["image_shape"]) != tuple(img_shape) or int(c["joints_dim"]) != joints_dim:
            raise CheckpointError(f"{out / 'agent.pt'} expects observations {tuple(c['image_shape'])} + "
                                  f"{c['joints_dim']} joints, the environment gives {tuple(img_shape)} + {joints_dim}")
        step0, episode0 = int(c["extra"]["steps"]), int(c["extra"]["episodes"])
        with open(out / "progress.csv") as f:
            kept = [r for r in csv.DictReader(f) if int(r["step"]) <= step0]  # episodes up to the checkpoint
        rows = [EpisodeLog(int(r["episode"]), int(r["step"]), float(r["return"]), int(r["length"]),
                           int(r["first_reward"]), r["terminated"] == "True", float(r["wall"])) for r in kept]
        warmup = step0 + min(cfg.warmup, 2 * cfg.batch)  # refill the replay (random actions), then learn
    (out / "config.json").write_text(json.dumps({"ddpg": asdict(cfg), "env": env_options or {}, "steps": steps,
                                                 "seed": seed, "parallel": parallel}, indent=2))
    replay = Replay(min(cfg.buffer, max(steps, 1)), (img_shape[0], img_shape[1], 3), joints_dim, k, seed)
    n_demo = int(round(cfg.batch * cfg.demo_share))
    if n_demo and not demos:
        raise RLError(f"ddpg.demo_share is {cfg.demo_share} but no demonstrations were given")
    demo_replay = None
    if n_demo:
        n_tr = sum(len(d.steps) for d in demos)
        demo_replay = Replay(n_tr, (img_shape[0], img_shape[1], 3), joints_dim, k, seed + 1, frame_capacity=n_tr + len(demos))
        for d in demos:
            demo_replay.start_episode(d.start)
            for tr in d.steps:
                demo_replay.add(*tr)
    if steps <= step0:
        return {"steps": step0, "episodes": episode0}
    header = ["episode", "step", "return", "length", "first_reward", "terminated", "wall", "updates"]
    fcsv = open(out / "progress.csv", "w", newline="")  # on resume: rewritten without episodes after the checkpoint
    writer = csv.writer(fcsv)
    writer.writerow(header)
    writer.writerows([r.get(h, "") for h in header] for r in kept)
    t0 = time.perf_counter()
    state = {"step": step0, "episode": episode0, "last_ckpt": step0}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, initial=step0, unit="step", dynamic_ncols=True)

    base_updates = agent.updates

    def learn_until(step):
        """Updates owed for ``step`` environment steps: updates_per_step per step after the warm-up."""
        if replay.size < cfg.batch:
            return None
        target = base_updates + max(0, int((step - warmup) * cfg.updates_per_step))
        stats = None
        while agent.updates < target:
            b = replay.sample(cfg.batch - n_demo, cfg.n_step, cfg.gamma)
            if n_demo:  # [demonstrations]
                dm = demo_replay.sample(n_demo, cfg.n_step, cfg.gamma)
                b = {key: np.concatenate([b[key], dm[key]]) for key in b}
                b["demo"] = np.arange(cfg.batch) >= cfg.batch - n_demo
            stats = agent.update(b)
        return stats

    best = {"ret": -math.inf}
    if resume and (out / "validation.csv").exists():
        with open(out / "validation.csv") as f:
            best["ret"] = max((float(r["mean_return"]) for r in csv.DictReader(f) if int(r["step"]) <= step0),
                              default=-math.inf)
    venv = {}

    def checkpoint():
        extra = {"steps": state["step"], "episodes": state["episode"]}
        save_agent(out / "agent.pt", agent, env_options or {}, extra)
        if keep_checkpoints:
            (out / "checkpoints").mkdir(exist_ok=True)
            save_agent(out / "checkpoints" / f"agent-{state['step']:07d}.pt", agent, env_options or {}, extra)
        if validate_episodes > 0 and state["step"] > warmup and state.get("validated") != state["step"]:
            state["validated"] = state["step"]
            if "env" not in venv:
                venv["env"] = (make_validation_env or make_env)()
            v = validate(venv["env"], agent, validate_episodes, seed)
            new = not (out / "validation.csv").exists()
            with open(out / "validation.csv", "a", newline="") as f:
                w = csv.writer(f)
                if new:
                    w.writerow(["step", "mean_return", "mean_steps_to_reward", "share_without_reward"])
                w.writerow([state["step"], f"{v['mean_return']:.4f}", f"{v['mean_steps_to_reward']:.3f}",
                            f"{v['share_without_reward']:.3f}"])
            if v["mean_return"] > best["ret"]:
                best["ret"] = v["mean_return"]
                save_agent(out / "best.pt", agent, env_options or {}, {**extra, "validation": v})
        fcsv.flush()
        _plot_returns(rows, out / "returns.png")
        state["last_ckpt"] = state["step"]

    def handle(kind, payload):
        if kind == "start":
            replay.start_episode(payload)
        elif kind == "step":
            replay.add(*payload)
            state["step"] += 1
            if bar is not None:
                bar.update(1)
        elif kind == "episode":
            ret, length, first, term = payload
            state["episode"] += 1
            row = EpisodeLog(state["episode"], state["step"], ret, length, first, term, time.perf_counter() - t0)
            rows.append(row)
            writer.writerow([row.episode, row.step, f"{ret:.4f}", length, first, term, f"{row.wall:.2f}", agent.updates])
            fcsv.flush()  # a live run's progress.csv is readable episode by episode
            if bar is not None:
                ma = np.mean([r.ret for r in rows[-20:]])
                bar.set_postfix(episodes=state["episode"], ret20=f"{ma:.2f}")

    if not parallel:
        rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
        noise = make_noise(cfg, rng)
        env = make_env()

        def on_step(kind, payload):
            handle(kind, payload)
            if kind == "step":
                learn_until(state["step"])
                if state["step"] - state["last_ckpt"] >= checkpoint_every:
                    checkpoint()

        _run_episodes(env, agent.act, noise, rng, step0, warmup, seed + 1000 * (episode0 + 1), on_step,
                      wait=lambda s: s < steps and time.monotonic() < deadline)
        env.close()
    else:
        ctx = mp.get_context("spawn")
        actor_kwargs = dict(channels=img_shape[2], size=img_shape[0], joints_dim=joints_dim, hidden=cfg.hidden,
                            filters=cfg.filters, convs=cfg.convs)
        params = {k_: v.detach().clone().cpu().share_memory_() for k_, v in agent.actor.state_dict().items()}
        shared = {"params": params, "lock": ctx.Lock(), "version": ctx.Value("l", 0)}
        allowed = ctx.Value("l", min(steps, warmup + cfg.max_lag))
        stop = ctx.Event()
        torch.set_num_threads(max(1, (os.cpu_count() or 2) - 1))
        generation = 0
        while state["step"] < steps and time.monotonic() < deadline:
            q = ctx.Queue(maxsize=4 * cfg.max_lag)
            start_step = state["step"]
            stop.clear()
            proc = ctx.Process(target=_actor_process, daemon=True, args=(
                make_env, seed + 1000 * (episode0 + 1) + 7919 * generation, cfg, actor_kwargs, shared, allowed, stop, q,
                start_step, warmup, int(np.random.SeedSequence([seed, 7, generation]).generate_state(1)[0])))
            proc.start()
            generation += 1
            episodes_here = 0
            while True:
                try:
                    kind, payload = q.get(timeout=1.0)
                except queue_mod.Empty:
                    if not proc.is_alive():
                        raise RuntimeError("the actor process died") from None
                    continue
                if kind == "exit":
                    break
                handle(kind, payload)
                if kind == "episode":
                    episodes_here += 1
                    if episodes_here >= episodes_per_process or state["step"] >= steps:
                        stop.set()  # recycle the rendering process (pybullet keeps removed shapes' memory)
                if kind == "step":
                    learn_until(state["step"])
                    with shared["lock"]:
                        for k_, v in agent.actor.state_dict().items():
                            shared["params"][k_].copy_(v)
                        shared["version"].value += 1
                    allowed.value = min(steps, max(warmup, state["step"]) + cfg.max_lag) if not stop.is_set() else 0
                    if state["step"] >= steps or time.monotonic() >= deadline:
                        stop.set()
                        allowed.value = 0
                    if state["step"] - state["last_ckpt"] >= checkpoint_every:
                        checkpoint()
            proc.join(timeout=10)
            if proc.is_alive():
                proc.kill()
            # episodes cut short by the recycle are not logged; the replay starts their successor afresh
            allowed.value = min(steps, max(warmup, state["step"]) + cfg.max_lag)
    if bar is not None:
        bar.close()
    checkpoint()
    fcsv.close()
    if "env" in venv:
        venv["env"].close()
    wall = time.perf_counter() - t0
    return {"steps": state["step"], "episodes": state["episode"], "updates": agent.updates, "wall_s": wall,
            "steps_per_s": (state["step"] - step0) / max(wall, 1e-9), "replay_bytes_per_transition": replay.bytes_per_transition,
            "demonstration_transitions": demo_replay.size if demo_replay is not None else 0,
            "mean_return_last20": float(np.mean([r.ret for r in rows[-20:]])) if rows else float("nan"),
            "best_validation_return": best["ret"] if math.isfinite(best["ret"]) else None}
