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

2. ``Agent``: the actor and critic (``berryrl.networks``), their targets and optimisers: ``act``,
   ``update``, ``td_error``, ``state_dict``.
3. ``train``: the loop. Experience comes from ``berryrl.actors`` (this process with ``parallel=False``:
   deterministic; else an actor process, as the paper ran it, with the update ratio still exact), goes
   into ``berryrl.replay.Replay``, is learned from, and is logged by ``berryrl.runlog.RunLog``;
   checkpoints are ``berryrl.checkpoint``'s and hold everything a resumed run needs.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from berrydata.atomic import atomic_write_json

from .actors import ActorProcess, actor_seeds, make_noise, serial_rollouts
from .checkpoint import CheckpointError, check_resumable, load_agent, save_agent
from .errors import RLError
from .networks import Actor, Critic, random_shift, to_tensor_images
from .replay import Replay
from .runlog import RunLog

__all__ = ["DDPGConfig", "PRESETS", "preset", "Agent", "train", "validate"]


# ---------------------------------------------------------------------------------------------------
# configuration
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
# the agent
# ---------------------------------------------------------------------------------------------------
class Agent:
    """Actor, critic, their targets and optimisers."""

    def __init__(self, cfg: DDPGConfig, image_shape: tuple[int, int, int], joints_dim: int, device="cpu",
                 seed: int = 0):
        self.cfg = cfg
        self.image_shape, self.joints_dim = tuple(image_shape), int(joints_dim)
        self.device = torch.device(device)
        s, _, c = image_shape
        heads = 2 if cfg.double_q else 1
        share = cfg.shared_encoder
        with torch.random.fork_rng(devices=[]):  # the initial weights from ``seed``; torch's global RNG untouched
            torch.manual_seed(seed)
            self.critic = Critic(c, s, joints_dim, cfg.hidden, cfg.filters, cfg.convs, heads).to(self.device)
            self.critic_target = Critic(c, s, joints_dim, cfg.hidden, cfg.filters, cfg.convs, heads).to(self.device)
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
        img = to_tensor_images(obs["image"][None], self.device)
        j = torch.from_numpy(np.asarray(obs["joints"], np.float32)[None]).to(self.device)
        return self.actor(img, j)[0].cpu().numpy().astype(np.float64)

    # -- learning ------------------------------------------------------------------------------
    def _tensors(self, b: dict):
        d = self.device
        img, nimg = to_tensor_images(b["image"], d), to_tensor_images(b["next_image"], d)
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


# ---------------------------------------------------------------------------------------------------
# the training loop
# ---------------------------------------------------------------------------------------------------
def validate(env, agent: Agent, episodes: int, seed: int = 0) -> dict:
    """The deterministic actor on validation plants VALID_PLANT_BASE + k (never trained on, never used
    by the final evaluation): mean return, mean steps to the first reward, share without one."""
    from .env import VALID_PLANT_BASE, rollout

    eps = [rollout(env, lambda obs, info: agent.act(obs), seed + k, VALID_PLANT_BASE + k, trajectory=False)
           for k in range(episodes)]
    got = [e.first_reward for e in eps if e.first_reward > 0]
    return {"mean_return": float(np.mean([e.ret for e in eps])),
            "mean_steps_to_reward": float(np.mean(got)) if got else float("nan"),
            "share_without_reward": 1.0 - len(got) / episodes}


def _demo_replay(demos: list, img_shape, joints_dim: int, seed: int) -> Replay:
    """[demonstrations] the fixed replay of planner demonstrations."""
    n = sum(len(d.steps) for d in demos)
    rp = Replay(n, (img_shape[0], img_shape[1], 3), joints_dim, img_shape[2] // 3, seed + 1, frame_capacity=n + len(demos))
    for d in demos:
        rp.start_episode(d.start)
        for tr in d.steps:
            rp.add(*tr)
    return rp


def train(make_env: Callable, cfg: DDPGConfig, steps: int, out, seed: int = 0, parallel: bool = True,
          device="cpu", resume: bool = False, checkpoint_every: int = 5000, env_options: dict | None = None,
          episodes_per_process: int | None = None, progress: bool = True, max_minutes: float | None = None,
          validate_episodes: int = 5, keep_checkpoints: bool = False,
          make_validation_env: Callable | None = None, demos: list | None = None, actors: int = 1) -> dict:
    """Train for ``steps`` environment steps; the run folder ``out`` gets progress.csv, returns.png and
    validation.csv (``RunLog``), agent.pt (latest, every ``checkpoint_every`` steps and at the end) and
    config.json; with ``validate_episodes`` > 0 each checkpoint is also run on that many validation
    plants and the best by mean return is kept as best.pt. ``keep_checkpoints`` also keeps every
    checkpoint as checkpoints/agent-<step>.pt (for a later choice, e.g. ``berryrl.experiments.select_snapshot``).
    Validation runs in ``make_validation_env()`` (default ``make_env``; the CLI gives it the paper's
    100-step episodes when training episodes are shorter). ``demos`` (``berryrl.demos.Demonstration``
    list) fill the fixed demonstration replay that ``cfg.demo_share`` of every batch is drawn from.

    ``make_env`` is a picklable zero-argument callable returning the environment. ``actors`` environments
    feed the one learner; ``parallel`` runs each in its own actor process (``ActorProcess``, replaced
    every ``episodes_per_process`` episodes), else this process steps them together, one batched
    oracle call for all (deterministic). ``resume``
    continues from ``out/agent.pt`` (networks, optimisers, counters and the log; the replay, which is not
    saved, is refilled without updates by ``min(warmup, 2 batch)`` steps of uniform random actions, then
    learning resumes). ``max_minutes`` stops earlier, cleanly (checkpoint and logs written), after that
    much wall time. Returns a summary dict."""
    deadline = math.inf if max_minutes is None else time.monotonic() + 60.0 * max_minutes
    if not (isinstance(actors, int) and actors >= 1):
        raise RLError(f"actors must be an integer >= 1, got {actors!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_env()
    img_shape, joints_dim = env.observation_space["image"].shape, env.observation_space["joints"].shape[0]
    env.close()
    n_demo = int(round(cfg.batch * cfg.demo_share))
    if n_demo and not demos:
        raise RLError(f"ddpg.demo_share is {cfg.demo_share} but no demonstrations were given")
    if demos and not n_demo:
        raise RLError(f"{len(demos)} demonstrations were given but ddpg.demo_share is {cfg.demo_share}: "
                      "no batch would draw from them")
    step0, episode0, warmup, log_state = 0, 0, cfg.warmup, None
    if not resume:
        agent = Agent(cfg, img_shape, joints_dim, device, seed)
    else:
        if not (out / "agent.pt").exists():
            raise CheckpointError(f"nothing to resume: {out / 'agent.pt'} does not exist")
        agent, c = load_agent(out / "agent.pt", device)
        check_resumable(out / "agent.pt", c, cfg, env_options, img_shape, joints_dim)
        step0, episode0, log_state = int(c["extra"]["steps"]), int(c["extra"]["episodes"]), c["extra"]["log"]
        warmup = step0 + min(cfg.warmup, 2 * cfg.batch)  # refill the replay (random actions), then learn
    atomic_write_json(out / "config.json", {"ddpg": asdict(cfg), "env": env_options or {}, "steps": steps,
                                            "seed": seed, "parallel": parallel, "actors": actors}, indent=2)
    replay = Replay(min(cfg.buffer, max(steps, 1)), (img_shape[0], img_shape[1], 3), joints_dim, img_shape[2] // 3, seed)
    demo_replay = _demo_replay(demos, img_shape, joints_dim, seed) if n_demo else None
    if steps <= step0:
        return {"steps": step0, "episodes": episode0}
    log = RunLog(out, log_state)
    t0 = time.perf_counter()
    step, episode, last_ckpt, validated = step0, episode0, step0, None
    base_updates = agent.updates
    venv = None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, initial=step0, unit="step", dynamic_ncols=True)

    def learn_until(step):
        """The updates owed for ``step`` environment steps: updates_per_step per step after the warm-up."""
        if replay.size < cfg.batch:
            return
        target = base_updates + max(0, int((step - warmup) * cfg.updates_per_step))
        while agent.updates < target:
            b = replay.sample(cfg.batch - n_demo, cfg.n_step, cfg.gamma)
            if n_demo:  # [demonstrations]
                dm = demo_replay.sample(n_demo, cfg.n_step, cfg.gamma)
                b = {key: np.concatenate([b[key], dm[key]]) for key in b}
                b["demo"] = np.arange(cfg.batch) >= cfg.batch - n_demo
            agent.update(b)

    def checkpoint():
        nonlocal validated, venv, last_ckpt
        extra = {"steps": step, "episodes": episode}
        if validate_episodes > 0 and step > warmup and validated != step:
            validated = step
            venv = venv or (make_validation_env or make_env)()
            v = validate(venv, agent, validate_episodes, seed)
            if log.validation(step, v):
                save_agent(out / "best.pt", agent, env_options or {}, {**extra, "validation": v, "log": log.state_dict()})
        extra["log"] = log.state_dict()
        save_agent(out / "agent.pt", agent, env_options or {}, extra)
        if keep_checkpoints:
            save_agent(out / "checkpoints" / f"agent-{step:07d}.pt", agent, env_options or {}, extra)
        log.checkpoint()
        last_ckpt = step

    env_seed = seed + 1000 * (episode0 + 1)
    threads = torch.get_num_threads()
    envs = []
    if parallel:
        source = ActorProcess(make_env, cfg, agent, steps, warmup, env_seed, seed, deadline, episodes_per_process,
                              actors)
        events, stepped = source.events(step0), source.stepped
        torch.set_num_threads(max(1, threads - actors))  # the actor processes have the other cores
    else:
        envs = [make_env() for _ in range(actors)]
        seeds, rngs = zip(*[actor_seeds(seed, env_seed, i) for i in range(actors)])
        rngs = [np.random.default_rng(r) for r in rngs]
        counter = iter(range(step0, steps))
        events = serial_rollouts(envs, agent.act, [make_noise(cfg, r) for r in rngs], rngs, warmup, seeds,
                                 claim=lambda: next(counter, None) if time.monotonic() < deadline else None)
        stepped = None
    try:
        for kind, payload, stream in events:
            if kind == "start":
                replay.start_episode(payload, stream)
            elif kind == "step":
                replay.add(*payload, stream=stream)
                step += 1
                if bar is not None:
                    bar.update(1)
                learn_until(step)
                if stepped is not None:
                    stepped(step)
                if step - last_ckpt >= checkpoint_every:
                    checkpoint()
            else:  # "episode"
                episode += 1
                payload.episode = episode
                log.episode(payload, step, time.perf_counter() - t0, agent.updates)
                if bar is not None:
                    bar.set_postfix(episodes=episode, ret20=f"{log.recent_return():.2f}")
        if bar is not None:
            bar.close()
        checkpoint()
    finally:
        events.close()  # an actor process still running is stopped
        torch.set_num_threads(threads)
        for env in envs:
            env.close()
        if venv is not None:
            venv.close()
        log.close()
    wall = time.perf_counter() - t0
    return {"steps": step, "episodes": episode, "updates": agent.updates, "wall_s": wall,
            "steps_per_s": (step - step0) / max(wall, 1e-9), "replay_bytes_per_transition": replay.bytes_per_transition,
            "demonstration_transitions": demo_replay.size if demo_replay is not None else 0,
            "mean_return_last20": log.recent_return(),
            "best_validation_return": log.best_return if math.isfinite(log.best_return) else None}
