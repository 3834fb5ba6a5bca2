"""The one place that picks a simulator backend: tasks receive the simulator it makes and never
construct one, so a new backend (MuJoCo Warp, to come) plugs in here without touching a task."""

from __future__ import annotations

from typing import Literal

import mujoco
import numpy as np

from biomimic.errors import ConfigError
from biomimic.sim.base import Simulator

Backend = Literal["mujoco_cpu", "mujoco_warp"]
BACKENDS: tuple[str, ...] = ("mujoco_cpu", "mujoco_warp")


def make_simulator(
    backend: str,
    model: mujoco.MjModel,
    num_envs: int,
    substeps: int,
    site_ids: np.ndarray,
    foot_sensor_adr: np.ndarray,
    nthread: int = 0,
    device: str = "cpu",
) -> Simulator:
    if backend == "mujoco_cpu":
        from biomimic.sim.mujoco_cpu import MujocoCPUSimulator

        return MujocoCPUSimulator(model, num_envs, substeps, site_ids, nthread, device, foot_sensor_adr)
    if backend == "mujoco_warp":  # GPU worlds, or Warp's CPU device (biomimic[gpu])
        from biomimic.sim.mujoco_warp import MujocoWarpSimulator

        return MujocoWarpSimulator(model, num_envs, substeps, site_ids, nthread, device, foot_sensor_adr)
    raise ConfigError(f"unknown simulator backend {backend!r}; available: {', '.join(BACKENDS)}")
