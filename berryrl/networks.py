"""DDPG's networks: the paper's convolutional encoder, the actor and the critic (Lillicrap et al. 2016).

Five 3x3, 32-filter, stride-2 convolutions, then two 200-unit fully connected layers; the critic takes
the action at its first fully connected layer; Lillicrap's initialisation (fan-in uniform, last layer
U(+-3e-4)). ``random_shift`` is DrQ's image augmentation; ``to_tensor_images`` scales uint8 frames to [0, 1].
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

__all__ = ["Encoder", "Actor", "Critic", "random_shift", "to_tensor_images", "act_batch"]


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


def to_tensor_images(img: np.ndarray, device) -> torch.Tensor:
    """(B, H, W, C) uint8 -> (B, C, H, W) float in [0, 1] (the original fed raw 0-255 values)."""
    return torch.from_numpy(np.ascontiguousarray(img)).to(device).permute(0, 3, 1, 2).float().div_(255.0)


@torch.no_grad()
def act_batch(actor: nn.Module, observations: list, device) -> np.ndarray:
    """``actor``'s deterministic actions (N, 2) for N observations, in one forward pass."""
    img = to_tensor_images(np.stack([o["image"] for o in observations]), device)
    j = torch.from_numpy(np.stack([np.asarray(o["joints"], np.float32) for o in observations])).to(device)
    return actor(img, j).cpu().numpy().astype(np.float64)
