"""Data-parallel training over torch.distributed: one process per device, one model replica each.

    torchrun --nproc_per_node 2 -m berrydet train DATA --out RUN ...     # any torchrun launch
    berrydet train DATA --out RUN --nproc 2                               # the same, launched for you

``berrydet.train`` asks ``Dist.from_env()`` whether it runs under a launcher (``WORLD_SIZE`` > 1 in
the environment, as torchrun sets it) and then: NCCL on GPUs (one per local rank), gloo on CPUs;
a ``DistributedSampler`` whose permutation of epoch e is the one process's (seed ``seed * 1000 +
e``); the global batch ``--batch`` split evenly over the ranks, so that the batches, the learning-rate
schedule and the steps do not depend on N; batch norm over the global batch (torch's
``SyncBatchNorm`` on GPUs, ``GlobalBatchNorm2d`` on CPUs, where torch's is not implemented);
validation, ``results.csv``, TensorBoard and checkpoints on rank 0 only.

``berrydet.launch.launch(cfg, nproc)`` is ``--nproc``: torch's elastic launcher (torchrun's engine) on this machine,
and a failed rank ends the run with a one-line error that names it. Several machines: run torchrun on
each with its rendezvous flags (``--nnodes``, ``--node_rank``, ``--rdzv_endpoint``; docs/detector.md).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

from .errors import DetError

__all__ = ["Dist", "GlobalBatchNorm2d", "global_batchnorm"]


@dataclass
class Dist:
    """This process's place in the run: rank, world size, local rank, its device."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")
    owns_group: bool = False  # this object initialised the process group (and closes it)
    bn_group: object = None  # the process group of the batch-norm moments (its own: no interleaving with DDP's)

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def active(self) -> bool:
        return self.world > 1

    @classmethod
    def from_env(cls, device: torch.device) -> "Dist":
        """One process (world 1) unless a launcher set ``WORLD_SIZE`` > 1; then joins the process group."""
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world <= 1:
            return cls(device=device)
        rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
        if device.type == "cuda":
            if local >= torch.cuda.device_count():
                raise DetError(f"rank {rank}: local rank {local} but {torch.cuda.device_count()} GPUs here")
            device = torch.device("cuda", local)
            torch.cuda.set_device(device)
        owns = not dist.is_initialized()
        if owns:
            dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
        bn = dist.new_group(backend="nccl" if device.type == "cuda" else "gloo")
        return cls(rank, world, local, device, owns, bn)

    def sum_(self, t: torch.Tensor) -> torch.Tensor:
        """All-reduce (sum) in place; the tensor itself in one process."""
        if self.active:
            dist.all_reduce(t)
        return t

    def barrier(self):
        if self.active:
            dist.barrier()

    def close(self):
        if self.owns_group and dist.is_initialized():
            dist.destroy_process_group()


class _AllSum(torch.autograd.Function):
    """All-reduce (sum) with autograd: the gradient of a sum over ranks is the sum of the ranks' gradients."""

    @staticmethod
    def forward(ctx, x, group):
        ctx.group = group
        y = x.clone()
        dist.all_reduce(y, group=group)
        return y

    @staticmethod
    def backward(ctx, grad):
        grad = grad.clone()
        dist.all_reduce(grad, group=ctx.group)
        return grad, None


class GlobalBatchNorm2d(nn.BatchNorm2d):
    """Batch norm over the batch of every rank of ``group``, on any device (torch's ``SyncBatchNorm``
    runs on CUDA only). In training the per-channel sums of x and x^2 and the element count are
    all-reduced with autograd: the gradient is that of one process seeing the whole batch. In
    evaluation it is ``BatchNorm2d``."""

    group = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.group is None:
            return super().forward(x)
        c = x.shape[1]
        n_local = torch.tensor([x.numel() / c], dtype=x.dtype, device=x.device)
        moments = _AllSum.apply(torch.cat([x.sum((0, 2, 3)), (x * x).sum((0, 2, 3)), n_local]), self.group)
        n = moments[-1]
        mean = moments[:c] / n
        var = (moments[c:2 * c] / n - mean * mean).clamp_min(0)
        with torch.no_grad():
            m = self.momentum if self.momentum is not None else 0.1
            self.running_mean.mul_(1 - m).add_(mean.detach(), alpha=m)
            self.running_var.mul_(1 - m).add_(var.detach() * (n / (n - 1).clamp_min(1)), alpha=m)
            self.num_batches_tracked.add_(1)
        inv = torch.rsqrt(var + self.eps) * self.weight
        return (x - mean.view(1, c, 1, 1)) * inv.view(1, c, 1, 1) + self.bias.view(1, c, 1, 1)


def global_batchnorm(model: nn.Module, d: Dist) -> nn.Module:
    """``model`` with every ``BatchNorm2d`` normalising over the global batch (nothing to do in one process)."""
    if not d.active:
        return model
    if d.device.type == "cuda":
        return nn.SyncBatchNorm.convert_sync_batchnorm(model, d.bn_group)

    def convert(m: nn.Module) -> nn.Module:
        if isinstance(m, nn.BatchNorm2d) and not isinstance(m, GlobalBatchNorm2d):
            g = GlobalBatchNorm2d(m.num_features, m.eps, m.momentum, m.affine, m.track_running_stats)
            g.load_state_dict(m.state_dict())
            g.group = d.bn_group
            return g.to(m.weight.device)
        for name, child in m.named_children():
            setattr(m, name, convert(child))
        return m

    return convert(model)
