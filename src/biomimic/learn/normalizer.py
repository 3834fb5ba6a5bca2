"""Running mean/variance observation normalization (parallel Welford update), saved with checkpoints."""

from __future__ import annotations

import torch
from torch import nn

from biomimic.learn.distributed import ONE, World, batch_moments


class RunningNormalizer(nn.Module):
    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.clip = clip
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(eps))

    @torch.no_grad()
    def update(self, x: torch.Tensor, world: World = ONE) -> None:
        """Fold in a batch of rows (every rank's, when training runs over several processes)."""
        batch_mean, batch_var, n = batch_moments(x, world)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta.square() * self.count * n / total) / total
        self.count = total

    def inverse(self, x: torch.Tensor) -> torch.Tensor:
        """Raw observations back from normalized ones (exact inside the clip range)."""
        return x * torch.sqrt(self.var + self.eps) + self.mean

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + self.eps)).clamp(-self.clip, self.clip)
