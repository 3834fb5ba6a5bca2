"""DeepMimic-style tracking reward terms: small pure functions over batched tensors.

Each term is `exp(-scale * error)`; the total is their weighted sum. Errors are means over
joints or sites so that scales transfer between bodies with different joint and site counts.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch


@dataclass
class RewardWeights:
    """Defaults: the public MuscleMimic configuration."""

    qpos: float = 0.1
    qvel: float = 0.1
    root_pos: float = 0.1
    root_vel: float = 0.1
    site_pos: float = 0.6
    site_ori: float = 0.01
    site_vel: float = 0.1


@dataclass
class RewardScales:
    """The `k` in exp(-k * error). The source gives no usable values (garbled), so these are
    chosen so that a typical early-training error gives a term of about exp(-1)."""

    qpos: float = 10.0  # mean squared joint angle error, rad^2
    qvel: float = 0.05  # mean squared joint velocity error, (rad/s)^2
    root_pos: float = 10.0  # squared root position error, m^2
    root_vel: float = 1.0  # squared root linear velocity error, (m/s)^2
    site_pos: float = 40.0  # mean squared site position error relative to the pelvis, m^2
    site_ori: float = 2.0  # mean squared site orientation error, rad^2
    site_vel: float = 1.0  # mean squared site velocity error relative to the pelvis, (m/s)^2


def mean_sq(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Mean squared difference over all but the first (batch) dimension."""
    return (a - b).square().flatten(1).mean(dim=1)


def mean_sq_norm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Mean over items of the squared vector-norm difference, for (N, items, 3) tensors."""
    return (a - b).square().sum(dim=-1).flatten(1).mean(dim=1)


def tracking_reward(
    errors: dict[str, torch.Tensor], weights: RewardWeights, scales: RewardScales
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Weighted sum of exp(-k * error) terms; also returns each term for logging."""
    w, k = asdict(weights), asdict(scales)
    terms = {name: torch.exp(-k[name] * err) for name, err in errors.items()}
    total = sum(w[name] * term for name, term in terms.items())
    return total, terms
