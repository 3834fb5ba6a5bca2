"""The one place that picks a simulator backend: tasks receive the simulator it makes and never
construct one, so a new backend plugs in here without touching a task."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from biomimic.errors import ConfigError
from biomimic.sim.base import Simulator

Backend = Literal["mujoco_cpu", "mujoco_warp"]
BACKENDS: tuple[str, ...] = ("mujoco_cpu", "mujoco_warp")
SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}


@dataclass
class SolverConfig:
    """Constraint-solver settings of the simulated model, for either backend; left at their
    defaults, the model's own (from its XML) are kept."""

    solver: Literal["model", "newton", "cg"] = "model"
    """'newton' (MuJoCo's default, fewest iterations), 'cg' (cheaper iterations: often faster on
    GPUs), or the model's own."""
    iterations: int = 0
    """Most solver iterations per step; 0: the model's."""
    ls_iterations: int = 0
    """Most line-search iterations per solver iteration; 0: the model's."""
    nconmax: int = 64
    """MuJoCo Warp: contacts per world it allocates for (contacts beyond are dropped)."""
    njmax: int = 256
    """MuJoCo Warp: constraint rows per world it allocates for."""

    def apply(self, model: mujoco.MjModel) -> mujoco.MjModel:
        """`model` with these settings: a copy where one differs, so a shared body model keeps its own."""
        if self.solver not in ("model", *SOLVERS):
            raise ConfigError(f"unknown solver {self.solver!r}; available: model, {', '.join(SOLVERS)}")
        if self.iterations < 0 or self.ls_iterations < 0 or self.nconmax < 1 or self.njmax < 1:
            raise ConfigError(f"solver settings must be positive (0: the model's iterations): {self}")
        if self.solver == "model" and not self.iterations and not self.ls_iterations:
            return model
        model = copy.deepcopy(model)
        if self.solver != "model":
            model.opt.solver = SOLVERS[self.solver]
        if self.iterations:
            model.opt.iterations = self.iterations
        if self.ls_iterations:
            model.opt.ls_iterations = self.ls_iterations
        return model


def check_device(device: str) -> None:
    """A device this machine has, named before anything is built on it."""
    import torch

    try:
        dev = torch.device(device)
    except RuntimeError:
        raise ConfigError(f"unknown device {device!r}: 'cpu', 'cuda' or 'cuda:N'") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            f"device {device!r}: this machine has no CUDA GPU (or this PyTorch is the CPU build); "
            "run on 'cpu' (MuJoCo C, or MuJoCo Warp on Warp's CPU device) or on a GPU machine"
        )
    if dev.type == "cuda" and (dev.index or 0) >= torch.cuda.device_count():
        raise ConfigError(f"device {device!r}: this machine has {torch.cuda.device_count()} CUDA GPU(s)")


def make_simulator(
    backend: str,
    model: mujoco.MjModel,
    num_envs: int,
    substeps: int,
    site_ids: np.ndarray,
    foot_sensor_adr: np.ndarray,
    nthread: int = 0,
    device: str = "cpu",
    solver: SolverConfig | None = None,
) -> Simulator:
    solver = solver or SolverConfig()
    model = solver.apply(model)
    if backend == "mujoco_cpu":
        from biomimic.sim.mujoco_cpu import MujocoCPUSimulator

        return MujocoCPUSimulator(model, num_envs, substeps, site_ids, nthread, device, foot_sensor_adr)
    if backend == "mujoco_warp":  # GPU worlds, or Warp's CPU device (biomimic[gpu])
        from biomimic.sim.mujoco_warp import MujocoWarpSimulator

        return MujocoWarpSimulator(
            model, num_envs, substeps, site_ids, nthread, device, foot_sensor_adr, solver.nconmax, solver.njmax
        )
    raise ConfigError(f"unknown simulator backend {backend!r}; available: {', '.join(BACKENDS)}")
