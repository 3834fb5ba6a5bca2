"""Data-parallel training over processes with `torch.distributed`, launched by `torchrun`: each
process (rank) steps its own environments and computes its own gradients; gradients, the
adaptive learning rate's KL and the observation normalizer's statistics are averaged over the
ranks, so every rank holds the same parameters after every update. Rank 0 alone writes the run
folder. Without `torchrun` (no `WORLD_SIZE` in the environment) there is one rank and every
function here is a no-op.

    torchrun --nproc-per-node 2 -m biomimic.cli train ...     # two CPU processes (gloo)
    torchrun --nproc-per-node 4 -m biomimic.cli train --task.device cuda ...   # four GPUs (NCCL), one each
    torchrun --nnodes 2 --node-rank 0 --rdzv-endpoint HOST:29500 --nproc-per-node 8 -m biomimic.cli train ...
"""

from __future__ import annotations

import atexit
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class World:
    rank: int = 0
    size: int = 1
    local_rank: int = 0
    local_size: int = 1
    device: str = "cpu"
    """Where this rank's tensors and collectives live: the CPU (gloo), or its own GPU (NCCL)."""

    @property
    def main(self) -> bool:
        """The rank that writes the run folder and the logs."""
        return self.rank == 0

    def share(self, count: int) -> int:
        """This rank's part of `count` CPU threads (at least one), shared by the ranks of a machine."""
        return max(1, count // self.local_size)


ONE = World()  # a single process


def init_world(device: str = "cpu") -> World:
    """The process group `torchrun` set up in the environment: gloo for tensors on the CPU, NCCL
    for tensors on GPUs."""
    env = os.environ
    size = int(env.get("WORLD_SIZE", "1"))
    if size == 1:
        return ONE
    local_rank, local = int(env.get("LOCAL_RANK", 0)), int(env.get("LOCAL_WORLD_SIZE", size))
    own = rank_device(device, local_rank)
    if own.startswith("cuda"):
        torch.cuda.set_device(own)  # NCCL's collectives run on the current device
    if not dist.is_initialized():
        dist.init_process_group("nccl" if own.startswith("cuda") else "gloo")
        # Left to interpreter shutdown, gloo's threads sometimes die joinable (std::terminate, exit -6).
        atexit.register(_close_group)
    return World(dist.get_rank(), dist.get_world_size(), local_rank, local, own)


def _close_group() -> None:
    if dist.is_initialized():
        dist.destroy_process_group()


def rank_device(device: str, local_rank: int) -> str:
    """A rank's own device: the GPU of its local rank when training on GPUs (each process of a
    node on its own card, whatever index `--task.device` names), else the CPU."""
    return f"cuda:{local_rank}" if torch.device(device).type == "cuda" else str(device)


def average_gradients(module: torch.nn.Module, world: World) -> None:
    """Every rank's gradients replaced by their mean over the ranks (one flat all-reduce)."""
    if world.size == 1:
        return
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= world.size
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()


def mean(value: float, world: World) -> float:
    """A scalar's mean over the ranks (e.g. the approximate KL the learning rate adapts to)."""
    if world.size == 1:
        return value
    t = torch.tensor([value], dtype=torch.float64, device=world.device)
    dist.all_reduce(t)
    return float(t) / world.size


def batch_moments(x: torch.Tensor, world: World) -> tuple[torch.Tensor, torch.Tensor, int]:
    """(mean, variance, count) of the rows of `x` over every rank's batch."""
    if world.size == 1:
        return x.mean(0), x.var(0, unbiased=False), x.shape[0]
    x64 = x.double()
    count = torch.tensor([float(x.shape[0])], dtype=torch.float64, device=x.device)
    sums = torch.cat([x64.sum(0), x64.square().sum(0), count])
    dist.all_reduce(sums)
    d = x.shape[1]
    n = float(sums[-1])
    m = sums[:d] / n
    var = (sums[d : 2 * d] / n - m.square()).clamp_min(0.0)
    return m.to(x.dtype), var.to(x.dtype), int(n)


def agree(value, world: World):
    """Rank 0's `value` (any picklable object) on every rank, e.g. a run's folder name."""
    if world.size == 1:
        return value
    box = [value]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def broadcast_state(module: torch.nn.Module, world: World) -> None:
    """Rank 0's parameters and buffers on every rank (after initialization or a resume)."""
    if world.size == 1:
        return
    for tensor in list(module.parameters()) + list(module.buffers()):
        dist.broadcast(tensor.data, src=0)
