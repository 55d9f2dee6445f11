"""The DDPG agent: ``Agent``, the actor and critic, their targets and optimisers (``act``, ``update``,
``td_error``, ``state_dict``), built from a ``berryrl.config.DDPGConfig``. Each departure from the paper is named where it acts (``berryrl.ddpg``'s docstring
lists them); the training loop is ``berryrl.ddpg.train``, the checkpoint file ``berryrl.checkpoint``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from berrydet.device import conv_memory_format

from .config import DDPGConfig
from .networks import Actor, Critic, act_batch, random_shift, to_tensor_images

__all__ = ["Agent"]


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
        # NHWC convolutions on a CPU (berrydet's ``conv_memory_format``): the frames arrive NHWC already
        # (``to_tensor_images``), and the update is about 1.3x faster; values and checkpoints are unchanged
        self.memory_format = conv_memory_format(self.device)
        for net in (self.critic, self.critic_target, self.actor, self.actor_target):
            net.to(memory_format=self.memory_format)
        self._opts = None  # (actor's, critic's), made on first use: an agent that only acts never imports
        self._opt_states = None  # the optimisers' machinery (torch.optim pulls in torch._dynamo: 1.6 s)
        # soft-updated pairs, each parameter once (a shared encoder belongs to the critic)
        self._soft = [(p, pt) for p, pt in zip(self.critic.parameters(), self.critic_target.parameters())]
        self._soft += [(p, pt) for p, pt in zip(self.actor.head_parameters(), self.actor_target.head_parameters())]
        self.gen = torch.Generator().manual_seed(seed)
        self.pad = max(1, s // 32) if cfg.augment else 0
        self.updates = 0

    def _optimisers(self):
        if self._opts is None:
            cfg = self.cfg
            actor_opt = torch.optim.Adam(self.actor.head_parameters(), lr=cfg.lr_actor)
            # coupled L2 (Adam's weight_decay adds critic_l2 * w to the gradient: an L2 penalty in the loss)
            critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr_critic, weight_decay=cfg.critic_l2)
            if self._opt_states is not None:  # loaded with the checkpoint before they were made
                actor_opt.load_state_dict(self._opt_states[0])
                critic_opt.load_state_dict(self._opt_states[1])
                self._opt_states = None
            self._opts = (actor_opt, critic_opt)
        return self._opts

    @property
    def actor_opt(self) -> torch.optim.Optimizer:
        return self._optimisers()[0]

    @property
    def critic_opt(self) -> torch.optim.Optimizer:
        return self._optimisers()[1]

    # -- acting --------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: dict) -> np.ndarray:
        """Deterministic action (2,) in [-1, 1] for one observation."""
        img = to_tensor_images(obs["image"][None], self.device)
        j = torch.from_numpy(np.asarray(obs["joints"], np.float32)[None]).to(self.device)
        return self.actor(img, j)[0].cpu().numpy().astype(np.float64)

    @torch.no_grad()
    def act_many(self, observations: list) -> np.ndarray:
        """Deterministic actions (N, 2) for N observations, in one forward pass."""
        return act_batch(self.actor, observations, self.device)

    def actor_kwargs(self) -> dict:
        """The arguments of an ``Actor`` that loads this actor's state dict in another process (with an
        encoder of its own where this actor reads the critic's)."""
        c = self.cfg
        return dict(channels=self.image_shape[2], size=self.image_shape[0], joints_dim=self.joints_dim,
                    hidden=c.hidden, filters=c.filters, convs=c.convs)

    # -- learning ------------------------------------------------------------------------------
    def _tensors(self, b: dict):
        d = self.device
        img, nimg = to_tensor_images(b["image"], d), to_tensor_images(b["next_image"], d)
        if self.pad:
            img, nimg = (random_shift(x, self.pad, self.gen).to(d).contiguous(memory_format=self.memory_format)
                         for x in (img, nimg))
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
        if self._opts is None:
            self._opt_states = (sd["actor_opt"], sd["critic_opt"])
        else:
            self.actor_opt.load_state_dict(sd["actor_opt"])
            self.critic_opt.load_state_dict(sd["critic_opt"])
        self.updates = int(sd["updates"])
