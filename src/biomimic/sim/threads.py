"""Sharing the CPU between the simulator's threads and PyTorch's.

MuJoCo's batch steps every environment on its own thread pool; PyTorch runs each operation on
its intra-op threads, which spin for a while after the operation ends. While a task steps, its
tensors are small (a few hundred rows), so more torch threads gain nothing, and their spinning
takes cores from the physics threads that run right after (measured with `biomimic bench`:
legs22 at 128 environments, the environment's rate went from 0.78 to 0.87 of raw stepping).
So rollouts and playback run torch on one thread; the PPO update, with large batches and no
physics beside it, uses the configured count.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


@contextlib.contextmanager
def torch_threads(count: int) -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)
