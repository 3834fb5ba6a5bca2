"""MuJoCo on the CPU, stepped by MuJoCo's own threaded batch (`mujoco.batch.Batch`).

One C call advances every environment for a whole control period on `nthread` threads; Python
only copies the batched arrays in and out, so nothing in a step loops over environments.
"""

from __future__ import annotations

import os

import mujoco
import mujoco.batch
import numpy as np
import torch

from biomimic.sim.base import SimState


class MujocoCPUSimulator:
    def __init__(self, model: mujoco.MjModel, num_envs: int, substeps: int, site_ids: np.ndarray,
                 nthread: int = 0, device: str = "cpu"):
        self.model = model
        self.num_envs = num_envs
        self.substeps = substeps
        self.control_dt = substeps * model.opt.timestep
        self.device = torch.device(device)
        self.nthread = nthread or os.cpu_count() or 1
        self.site_ids = np.asarray(site_ids, dtype=np.int64)
        self.batch = mujoco.batch.Batch(model, num_envs, nthread=self.nthread, persistent=True)
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._act = self.batch.bind("act")
        self._ctrl = self.batch.bind("ctrl")
        self._time = self.batch.bind("time")
        self._outputs = {
            name: self.batch.bind(name)
            for name in ("site_xpos", "site_xmat", "sensordata", "actuator_length", "actuator_velocity",
                         "actuator_force")
        }
        self.batch.reset()
        self._state: SimState | None = None

    def _t(self, array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32)).to(self.device)

    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor,
              act: torch.Tensor | None = None) -> None:
        ids = env_ids.cpu().numpy().astype(np.int64)
        if len(ids) == 0:
            return
        if not (torch.isfinite(qpos).all() and torch.isfinite(qvel).all()):
            raise ValueError(f"reset state for environments {ids.tolist()} has NaN or infinite values")
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[ids] = qpos.detach().cpu().double().numpy()
        self._qvel[ids] = qvel.detach().cpu().double().numpy()
        if act is not None and self.model.na:
            self._act[ids] = act.detach().cpu().double().numpy()
        self.batch.forward(ids)
        self._state = None

    def step(self, ctrl: torch.Tensor) -> torch.Tensor:
        self._ctrl[:] = ctrl.detach().cpu().double().numpy()
        before = self._time.copy()
        failed = np.zeros(self.num_envs, dtype=bool)
        try:
            self.batch.step(nstep=self.substeps, stage=mujoco.mjtStage.mjSTAGE_VEL)
        except mujoco.batch.SimulationError as err:
            failed[np.asarray(err.ids, dtype=np.int64)] = True
        # MuJoCo resets a diverging simulation itself, so its clock falls behind; NaN can slip through.
        dt = self.model.opt.timestep
        failed |= self._time.reshape(-1) < before.reshape(-1) + self.control_dt - 0.5 * dt
        failed |= ~np.isfinite(self._qpos).all(axis=1) | ~np.isfinite(self._qvel).all(axis=1)
        self._state = None
        return torch.from_numpy(failed).to(self.device)

    def state(self) -> SimState:
        if self._state is None:
            o = self._outputs
            n = self.num_envs
            self._state = SimState(
                qpos=self._t(self._qpos),
                qvel=self._t(self._qvel),
                act=self._t(self._act),
                site_pos=self._t(o["site_xpos"].reshape(n, -1, 3)[:, self.site_ids]),
                site_mat=self._t(o["site_xmat"].reshape(n, -1, 3, 3)[:, self.site_ids]),
                sensordata=self._t(o["sensordata"]),
                muscle_length=self._t(o["actuator_length"]),
                muscle_velocity=self._t(o["actuator_velocity"]),
                muscle_force=self._t(o["actuator_force"]),
            )
        return self._state
