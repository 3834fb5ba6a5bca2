"""Actor-critic MLPs: SiLU, LayerNorm, orthogonal init and gated residual blocks (as MuscleMimic)."""

from __future__ import annotations

import math

import torch
from torch import nn


def _orthogonal(layer: nn.Linear, gain: float) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


class GatedResidualBlock(nn.Module):
    """x + sigmoid(g(h)) * f(h), h = LayerNorm(x): the gate lets a block start near identity."""

    def __init__(self, width: int):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.value = _orthogonal(nn.Linear(width, width), math.sqrt(2))
        self.gate = _orthogonal(nn.Linear(width, width), 1.0)
        nn.init.constant_(self.gate.bias, -1.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.norm(x)
        return x + torch.sigmoid(self.gate(h)) * nn.functional.silu(self.value(h))


class ResidualMLP(nn.Module):
    def __init__(self, in_dim: int, out_dim: int, width: int, blocks: int, out_gain: float):
        super().__init__()
        self.inp = nn.Sequential(_orthogonal(nn.Linear(in_dim, width), math.sqrt(2)), nn.SiLU())
        self.blocks = nn.Sequential(*[GatedResidualBlock(width) for _ in range(blocks)])
        self.out = nn.Sequential(nn.LayerNorm(width), _orthogonal(nn.Linear(width, out_dim), out_gain))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.blocks(self.inp(x)))


class ActorCritic(nn.Module):
    """Gaussian policy with a learned, state-independent log standard deviation, and a critic."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        width: int = 256,
        blocks: int = 2,
        init_log_std: float = -0.5,
        max_std: float = 0.0,
    ):
        super().__init__()
        self.actor = ResidualMLP(obs_dim, act_dim, width, blocks, out_gain=0.01)
        self.critic = ResidualMLP(obs_dim, 1, width, blocks, out_gain=1.0)
        self.log_std = nn.Parameter(torch.full((act_dim,), init_log_std))
        self.max_log_std = min(math.log(max_std), 1.0) if max_std > 0 else 1.0

    def std(self) -> torch.Tensor:
        return self.log_std.clamp(-5.0, self.max_log_std).exp()

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        mean = self.actor(obs)
        std = self.std().expand_as(mean)
        return torch.distributions.Normal(mean, std, validate_args=False)  # validation costs more than the MLP

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)

    def act_deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor(obs)
