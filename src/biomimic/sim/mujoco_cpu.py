"""MuJoCo on the CPU, stepped by MuJoCo's own threaded batch (`mujoco.batch.Batch`).

One C call advances every environment for a whole control period on `nthread` threads; Python
only copies the batched arrays in and out, so nothing in a step loops over environments.
"""

from __future__ import annotations

import copy
import os

import mujoco
import mujoco.batch
import numpy as np
import torch

from biomimic.sim.base import DynamicsScales, GroundVariants, SimState


class MujocoCPUSimulator:
    def __init__(
        self,
        model: mujoco.MjModel,
        num_envs: int,
        substeps: int,
        site_ids: np.ndarray,
        nthread: int = 0,
        device: str = "cpu",
        foot_sensor_adr: np.ndarray | None = None,
    ):
        self.model = model
        self.num_envs = num_envs
        self.substeps = substeps
        self.control_dt = substeps * model.opt.timestep
        self.device = torch.device(device)
        self.nthread = nthread or os.cpu_count() or 1
        # Tracked sites are read through their bodies' poses: binding site_xpos/xmat would copy every
        # site of the model (hundreds of muscle via-points) out of the batch after each call.
        self.site_ids = np.asarray(site_ids, dtype=np.int64)
        self._site_body = model.site_bodyid[self.site_ids]
        self._site_local_pos = torch.as_tensor(model.site_pos[self.site_ids], dtype=torch.float32)
        site_quat = model.site_quat[self.site_ids]
        local_mat = np.empty((len(self.site_ids), 9))
        for i, q in enumerate(site_quat):
            mujoco.mju_quat2Mat(local_mat[i], q)
        self._site_local_mat = torch.as_tensor(local_mat.reshape(-1, 3, 3), dtype=torch.float32)
        self._site_root = model.body_rootid[self._site_body]
        self._foot_adr = np.asarray(foot_sensor_adr if foot_sensor_adr is not None else [], dtype=np.int64)
        self.batch = mujoco.batch.Batch(model, num_envs, nthread=self.nthread, persistent=True)
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._act = self.batch.bind("act")
        self._ctrl = self.batch.bind("ctrl")
        self._time = self.batch.bind("time")
        self._outputs = {
            name: self.batch.bind(name)
            for name in (
                "xpos",
                "xmat",
                "cvel",
                "subtree_com",
                "sensordata",
                "actuator_length",
                "actuator_velocity",
                "actuator_force",
                "qfrc_actuator",
            )
        }
        self.batch.reset()
        self._variants = np.empty(0, dtype=object)  # ground variants (set_ground_variants), if any
        self._scaled = False  # dynamics scales set (set_dynamics_scales)
        self._state: SimState | None = None
        self._stale: np.ndarray | None = None  # rows of _state that a reset made out of date

    def _t(self, array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32)).to(self.device)

    def reset(
        self, env_mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, act: torch.Tensor | None = None
    ) -> None:
        ids = _rows(env_mask, self.num_envs)  # the physics is on the host: it reads the mask there
        if len(ids) == 0:
            return
        qpos, qvel = qpos.detach().cpu().double().numpy()[ids], qvel.detach().cpu().double().numpy()[ids]
        if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
            raise ValueError(f"reset state for environments {ids.tolist()} has NaN or infinite values")
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[ids] = qpos
        self._qvel[ids] = qvel
        if act is not None and self.model.na:
            self._act[ids] = act.detach().cpu().double().numpy()[ids]
        self.batch.forward(ids)
        if self._state is not None:  # after a reset only those rows changed
            self._stale = ids if self._stale is None else np.union1d(self._stale, ids)

    def set_ground_variants(self, variants: GroundVariants) -> None:
        """A copy of the model per variant: copying is cheaper than compiling again, and a copy
        keeps MjData's layout, so one batch can run environments on different grounds."""
        if self._scaled:
            raise ValueError("ground variants with dynamics scales are not supported yet (one model copy per pair)")
        models = [self._ground_model(variants, k) for k in range(variants.count)]
        self._variants = np.empty(len(models), dtype=object)
        self._variants[:] = list(models)
        self._env_models = np.repeat(self._variants[:1], self.num_envs)
        self.batch.set_models(list(self._env_models))

    def _ground_model(self, variants: GroundVariants, k: int) -> mujoco.MjModel:
        out = copy.copy(self.model)
        if variants.heights is not None:
            hid = mujoco.mj_name2id(out, mujoco.mjtObj.mjOBJ_HFIELD, "terrain")
            heights = np.asarray(variants.heights[k])
            if hid < 0 or heights.shape != (out.hfield_nrow[hid], out.hfield_ncol[hid]):
                raise ValueError(f"the model has no height field 'terrain' of this variant's size {heights.shape}")
            adr = out.hfield_adr[hid]
            out.hfield_data[adr : adr + heights.size] = heights.ravel()
        if variants.friction is not None:
            out.geom_friction[:, 0] = float(variants.friction[k])
        return out

    def set_dynamics_scales(self, scales: DynamicsScales) -> None:
        """A model copy per environment with its actuators and masses scaled (environments with
        equal factors share one). Per-environment ground variants and dynamics scales do not
        combine yet: each would need its own copy per pair."""
        if len(self._variants):
            raise ValueError("dynamics scales with ground variants are not supported yet (one model copy per pair)")
        m0, n = self.model, self.num_envs
        gain, force = np.asarray(scales.gain, dtype=np.float64), np.asarray(scales.force, dtype=np.float64)
        mass = np.ones((n, m0.nbody)) if scales.mass is None else np.asarray(scales.mass, dtype=np.float64)
        shapes = {"gain": ((n, m0.nu), gain), "force": ((n, m0.nu), force), "mass": ((n, m0.nbody), mass)}
        for name, (shape, a) in shapes.items():
            if a.shape != shape or not (np.isfinite(a).all() and (a > 0).all()):
                raise ValueError(f"dynamics scales: {name} must be positive and finite, shape {shape}, got {a.shape}")
        models: dict[bytes, mujoco.MjModel] = {}
        env_models = []
        for g, f, w in zip(gain, force, mass, strict=True):
            key = g.tobytes() + f.tobytes() + w.tobytes()
            if key not in models:
                models[key] = _scaled_model(m0, g, f, w)
            env_models.append(models[key])
        self._env_models = np.empty(n, dtype=object)
        self._env_models[:] = env_models
        self._scaled = True
        self.batch.set_models(env_models)

    def assign_variants(self, env_mask: torch.Tensor, variant_ids: torch.Tensor) -> None:
        if not len(self._variants):
            raise ValueError("assign_variants before set_ground_variants: there are no variants to run on")
        ids = _rows(env_mask, self.num_envs)
        self._env_models[ids] = self._variants[variant_ids.cpu().numpy()[ids]]
        self.batch.set_models(list(self._env_models))  # model pointers only: cheap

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
        self._state, self._stale = None, None
        return torch.from_numpy(failed).to(self.device)

    def _read(self, rows: np.ndarray | slice) -> SimState:
        o = self._outputs
        n = self.num_envs
        body_pos = self._t(o["xpos"].reshape(n, -1, 3)[rows][:, self._site_body])
        body_mat = self._t(o["xmat"].reshape(n, -1, 3, 3)[rows][:, self._site_body])
        site_pos = body_pos + (body_mat @ self._site_local_pos.unsqueeze(-1)).squeeze(-1)
        # cvel is (angular, linear) velocity about the kinematic tree's subtree centre of mass.
        cvel = self._t(o["cvel"].reshape(n, -1, 6)[rows][:, self._site_body])
        com = self._t(o["subtree_com"].reshape(n, -1, 3)[rows][:, self._site_root])
        site_vel = cvel[..., 3:] + torch.cross(cvel[..., :3], site_pos - com, dim=-1)
        sensordata = self._t(o["sensordata"][rows])
        return SimState(
            qpos=self._t(self._qpos[rows]),
            qvel=self._t(self._qvel[rows]),
            act=self._t(self._act[rows]),
            site_pos=site_pos,
            site_mat=body_mat @ self._site_local_mat,
            site_vel=site_vel,
            tree_com=com,
            sensordata=sensordata,
            foot_force=sensordata[:, self._foot_adr],
            muscle_length=self._t(o["actuator_length"][rows]),
            muscle_velocity=self._t(o["actuator_velocity"][rows]),
            muscle_force=self._t(o["actuator_force"][rows]),
            actuator_torque=self._t(o["qfrc_actuator"][rows]),
        )

    def state(self) -> SimState:
        if self._state is None:
            self._state = self._read(slice(None))
        elif self._stale is not None:
            # New tensors (not in-place writes): callers may still hold the previous state.
            fresh = self._read(self._stale)
            ids = torch.as_tensor(self._stale, device=self.device)
            updated = {}
            for name, old in vars(self._state).items():
                new = old.clone()
                new[ids] = getattr(fresh, name)
                updated[name] = new
            self._state = SimState(**updated)
        self._stale = None
        return self._state


def _scaled_model(model: mujoco.MjModel, gain: np.ndarray, force: np.ndarray, mass: np.ndarray) -> mujoco.MjModel:
    """A copy of `model` with scaled actuators and bodies; its derived constants (subtree
    masses, inverse inertias the solver's softness reads) recomputed for the new masses."""
    m = copy.copy(model)
    m.actuator_gainprm[:, 0] *= gain
    m.actuator_biasprm[:, 1:3] *= gain[:, None]  # a position actuator's -kp, -kv
    m.actuator_forcerange *= force[:, None]
    if not np.all(mass == 1.0):
        m.body_mass[:] *= mass
        m.body_inertia[:] *= mass[:, None]
        mujoco.mj_setConst(m, mujoco.MjData(m))
    return m


def _rows(env_mask: torch.Tensor, num_envs: int) -> np.ndarray:
    mask = env_mask.detach().cpu().numpy()
    if mask.dtype != np.bool_ or mask.shape != (num_envs,):
        raise ValueError(f"environments are chosen by a ({num_envs},) bool mask, got {mask.dtype} {mask.shape}")
    return np.flatnonzero(mask)
