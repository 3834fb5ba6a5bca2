"""The batched simulator interface every backend implements (MuJoCo CPU now, MuJoCo Warp later).

Tasks see only this: batched torch tensors in, batched torch tensors out. No task code calls
MuJoCo, so a GPU backend that fills the same `SimState` on its device runs the same tasks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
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
    tree_com: torch.Tensor  # (N, S, 3) centre of mass of the kinematic tree each tracked site is on (world)
    sensordata: torch.Tensor  # (N, nsensordata): touch sensors etc.
    foot_force: torch.Tensor  # (N, F) normal contact force on each foot touch sensor (N)
    muscle_length: torch.Tensor  # (N, nu)
    muscle_velocity: torch.Tensor  # (N, nu)
    muscle_force: torch.Tensor  # (N, nu)
    actuator_torque: torch.Tensor  # (N, nv) generalized force of the muscles (joint torques, N m)

    def entity(self, index: EntityLayout) -> EntityState:
        """One entity's part of the state (views where its columns are contiguous)."""
        q, v = self.qpos[:, index.qpos], self.qvel[:, index.qvel]
        return EntityState(
            qpos=q,
            qvel=v,
            act=self.act[:, index.act],
            site_pos=self.site_pos[:, index.site_rows],
            site_mat=self.site_mat[:, index.site_rows],
            site_vel=self.site_vel[:, index.site_rows],
            com=self.tree_com[:, index.site_rows][:, 0],
            foot_force=self.foot_force[:, index.foot_rows],
            muscle_length=self.muscle_length[:, index.actuators],
            muscle_velocity=self.muscle_velocity[:, index.actuators],
            muscle_force=self.muscle_force[:, index.actuators],
            actuator_torque=self.actuator_torque[:, index.qvel],
            root_q=index.root_q,
            root_v=index.root_v,
        )


class EntityLayout(Protocol):
    """Where an entity's columns sit in the simulator's arrays (`bodies.entity.EntityIndex`)."""

    qpos: slice | np.ndarray
    qvel: slice | np.ndarray
    act: slice | np.ndarray
    actuators: slice | np.ndarray
    site_rows: slice
    foot_rows: slice
    root_q: int | None
    root_v: int | None


class RootViews:
    """The free root's columns of a state in one body's layout (`qpos`, `qvel` with leading
    batch dims; `root_q`, `root_v` its addresses): position, quaternion (w, x, y, z), linear
    velocity (world frame) and angular velocity (root frame), as MuJoCo's free joint has them."""

    qpos: torch.Tensor
    qvel: torch.Tensor
    root_q: int | None
    root_v: int | None

    @property
    def root_pos(self) -> torch.Tensor:
        return self.qpos[..., self.root_q : self.root_q + 3]

    @property
    def root_quat(self) -> torch.Tensor:
        return self.qpos[..., self.root_q + 3 : self.root_q + 7]

    @property
    def root_height(self) -> torch.Tensor:
        return self.qpos[..., self.root_q + 2]

    @property
    def root_lin_vel(self) -> torch.Tensor:
        return self.qvel[..., self.root_v : self.root_v + 3]

    @property
    def root_ang_vel(self) -> torch.Tensor:
        return self.qvel[..., self.root_v + 3 : self.root_v + 6]


@dataclass
class EntityState(RootViews):
    """One entity's state, in its own body's layout (the columns of its Motions)."""

    qpos: torch.Tensor  # (N, entity nq)
    qvel: torch.Tensor  # (N, entity nv)
    act: torch.Tensor
    site_pos: torch.Tensor  # (N, S, 3) its mimic sites
    site_mat: torch.Tensor
    site_vel: torch.Tensor
    com: torch.Tensor  # (N, 3) its centre of mass (of the tree its root site is on: a free body's whole)
    foot_force: torch.Tensor  # (N, F)
    muscle_length: torch.Tensor
    muscle_velocity: torch.Tensor
    muscle_force: torch.Tensor
    actuator_torque: torch.Tensor  # (N, entity nv)
    root_q: int | None  # free root: position at root_q..+3, quaternion (w, x, y, z) after it
    root_v: int | None  # free root: linear velocity (world) at root_v..+3, angular (local) after it


@dataclass(frozen=True)
class GroundVariants:
    """Grounds environments can stand on, as data each backend applies in its own way (the CPU
    backend keeps a model copy per variant; a GPU backend writes batched model fields). Variant
    k has height field `heights[k]` (the scene's terrain `terrain`, normalized to its elevation
    scale) and sliding friction `friction[k]` on every geom; None keeps the scene's own."""

    heights: np.ndarray | None = None  # (K, nrow, ncol) in [0, 1]
    friction: np.ndarray | None = None  # (K,)

    @property
    def count(self) -> int:
        counts = {len(a) for a in (self.heights, self.friction) if a is not None}
        if len(counts) != 1:
            raise ValueError(f"ground variants need heights and/or frictions for the same count, got {counts}")
        return counts.pop()


@dataclass(frozen=True)
class DynamicsScales:
    """Per-environment factors on the model, as data (an impaired or heavier person is a
    scaling, not another model): `gain` multiplies each position actuator's stiffness and
    damping (a muscle's force), `force` its torque cap, each (N, nu); `mass`, (N, nbody) or
    None, each body's mass and inertia. Ones leave the model's own."""

    gain: np.ndarray
    force: np.ndarray
    mass: np.ndarray | None = None


class Simulator(Protocol):
    num_envs: int
    device: torch.device
    control_dt: float

    def reset(
        self, env_mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, act: torch.Tensor | None = None
    ) -> None:
        """Put the environments of `env_mask` ((N,) bool) into their rows of the given (N, ...)
        states (and recompute derived quantities); the other rows are ignored. A mask, not a
        list, so callers keep fixed shapes and never read which environments ended."""

    def set_ground_variants(self, variants: GroundVariants) -> None:
        """The grounds environments can run on instead of the scene's own (terrain heights,
        friction); every environment starts on variant 0."""

    def set_dynamics_scales(self, scales: DynamicsScales) -> None:
        """Scale each environment's actuators and body masses from its next step on (see
        `DynamicsScales`)."""

    def assign_variants(self, env_mask: torch.Tensor, variant_ids: torch.Tensor) -> None:
        """Run the environments of `env_mask` on their entries of `variant_ids` (N,) from their
        next step on."""

    def step(self, ctrl: torch.Tensor) -> torch.Tensor:
        """Apply `ctrl` (N, nu) for one control period; return a bool (N,) mask of environments
        whose simulation went unstable (NaN, MuJoCo error or auto-reset). Those need a reset."""

    def state(self) -> SimState:
        """Batched state after the last reset/step."""
