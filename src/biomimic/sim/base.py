"""The batched simulator interface every backend implements (MuJoCo CPU now, MuJoCo Warp later).

Tasks see only this: batched torch tensors in, batched torch tensors out. No task code calls
MuJoCo, so a GPU backend that fills the same `SimState` on its device runs the same tasks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import torch


@dataclass
class SimState:
    """State after the last call, one row per environment (float32 on the simulator's device)."""

    qpos: torch.Tensor  # (N, nq)
    qvel: torch.Tensor  # (N, nv)
    act: torch.Tensor  # (N, na) muscle activations
    site_pos: torch.Tensor  # (N, S, 3) tracked (mimic) sites, world frame
    site_mat: torch.Tensor  # (N, S, 3, 3)
    site_vel: torch.Tensor  # (N, S, 3) linear velocity of the tracked sites, world frame
    sensordata: torch.Tensor  # (N, nsensordata): touch sensors etc.
    foot_force: torch.Tensor  # (N, F) normal contact force on each foot touch sensor (N)
    muscle_length: torch.Tensor  # (N, nu)
    muscle_velocity: torch.Tensor  # (N, nu)
    muscle_force: torch.Tensor  # (N, nu)
    actuator_torque: torch.Tensor  # (N, nv) generalized force of the muscles (joint torques, N m)


class Simulator(Protocol):
    num_envs: int
    device: torch.device
    control_dt: float

    def reset(
        self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, act: torch.Tensor | None = None
    ) -> None:
        """Put environments `env_ids` into the given states (and recompute derived quantities)."""

    def set_variants(self, models: Sequence) -> None:
        """Models that environments can run on instead of the simulator's own: variants of it
        with other parameters but the same layout (e.g. other terrain heights or friction)."""

    def assign_variants(self, env_ids: torch.Tensor, variant_ids: torch.Tensor) -> None:
        """Run environments `env_ids` on these variants from their next step on."""

    def step(self, ctrl: torch.Tensor) -> torch.Tensor:
        """Apply `ctrl` (N, nu) for one control period; return a bool (N,) mask of environments
        whose simulation went unstable (NaN, MuJoCo error or auto-reset). Those need a reset."""

    def state(self) -> SimState:
        """Batched state after the last reset/step."""
