"""MuJoCo Warp (`mujoco_warp`): one model, N worlds, stepped by Warp kernels on a GPU or on the
CPU (`biomimic[gpu]` installs it). The state is read as torch views of Warp's arrays on the same
device (`wp.to_torch`, no host copies); per-world friction, actuator gains, torque caps and body
masses are batched model fields.

Not yet: per-world terrain heights (MuJoCo Warp shares one height field among worlds), derived
mass constants after a mass scale (`mj_setConst` has no Warp counterpart here), CUDA graph
capture of the substeps.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from biomimic.errors import ConfigError
from biomimic.sim.base import DynamicsScales, GroundVariants, SimState


def import_warp():
    try:
        import mujoco_warp
        import warp
    except ImportError as exc:
        raise ConfigError(
            "the mujoco_warp backend needs MuJoCo Warp: pip install 'biomimic[gpu]' (mujoco-warp, warp-lang)"
        ) from exc
    warp.config.quiet = True
    return warp, mujoco_warp


def _quat_to_mat(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions (w, x, y, z) -> (..., 3, 3)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))  # fmt: skip


def warp_device(device: torch.device) -> str:
    """Warp's name for a torch device ('cpu', 'cuda:0', ...)."""
    return "cpu" if device.type == "cpu" else f"cuda:{device.index or 0}"


class MujocoWarpSimulator:
    BATCHED = (
        "geom_friction",
        "actuator_gainprm",
        "actuator_biasprm",
        "actuator_forcerange",
        "body_mass",
        "body_inertia",
    )

    def __init__(
        self,
        model: mujoco.MjModel,
        num_envs: int,
        substeps: int,
        site_ids: np.ndarray,
        nthread: int = 0,
        device: str = "cpu",
        foot_sensor_adr: np.ndarray | None = None,
        nconmax: int = 64,
        njmax: int = 256,
    ):
        self.wp, self.mjw = import_warp()
        self.model = model
        self.num_envs = num_envs
        self.substeps = substeps
        self.control_dt = substeps * model.opt.timestep
        self.device = torch.device(device)
        self.wp_device = warp_device(self.device)
        self.site_ids = torch.as_tensor(np.asarray(site_ids, dtype=np.int64), device=self.device)
        self._site_root = torch.as_tensor(
            model.body_rootid[model.site_bodyid[np.asarray(site_ids)]], device=self.device
        )
        self._site_body = torch.as_tensor(model.site_bodyid[np.asarray(site_ids)], device=self.device)
        self._foot_adr = torch.as_tensor(
            np.asarray(foot_sensor_adr if foot_sensor_adr is not None else [], dtype=np.int64)
        )
        with self.wp.ScopedDevice(self.wp_device):
            self.mw = self.mjw.put_model(model, batch_sizes={name: num_envs for name in self.BATCHED})
            self.dw = self.mjw.put_data(model, mujoco.MjData(model), nworld=num_envs, nconmax=nconmax, njmax=njmax)
            self.mjw.forward(self.mw, self.dw)
        view = lambda name: self.wp.to_torch(getattr(self.dw, name))  # noqa: E731 (zero-copy views)
        self._qpos, self._qvel, self._ctrl, self._act = view("qpos"), view("qvel"), view("ctrl"), view("act")
        self._views = {name: view(name) for name in ("site_xpos", "site_xquat", "cvel", "subtree_com", "sensordata",
                                                      "actuator_length", "actuator_velocity", "actuator_force",
                                                      "qfrc_actuator")}  # fmt: skip
        self._model_views = {name: self.wp.to_torch(getattr(self.mw, name)) for name in self.BATCHED}
        self._built = {name: v.clone() for name, v in self._model_views.items()}  # the model as compiled, per world
        self._frictions: torch.Tensor | None = None

    def _run(self, fn) -> None:
        with self.wp.ScopedDevice(self.wp_device):
            fn(self.mw, self.dw)

    def reset(
        self, env_mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, act: torch.Tensor | None = None
    ) -> None:
        if env_mask.dtype != torch.bool or env_mask.shape != (self.num_envs,):
            got = f"{env_mask.dtype} {tuple(env_mask.shape)}"
            raise ValueError(f"environments are chosen by a ({self.num_envs},) bool mask, got {got}")
        rows = env_mask.to(self.device).unsqueeze(1)
        bad = rows.squeeze(1) & ~(torch.isfinite(qpos).all(1) & torch.isfinite(qvel).all(1)).to(self.device)
        if bool(bad.any()):
            raise ValueError(
                f"reset state for environments {torch.nonzero(bad).flatten().tolist()} has NaN or infinite values"
            )
        self._qpos.copy_(torch.where(rows, qpos.to(self._qpos), self._qpos))
        self._qvel.copy_(torch.where(rows, qvel.to(self._qvel), self._qvel))
        if self.model.na:
            start = torch.zeros_like(self._act) if act is None else act.to(self._act)
            self._act.copy_(torch.where(rows, start, self._act))
        self._run(self.mjw.forward)

    def set_ground_variants(self, variants: GroundVariants) -> None:
        if variants.heights is not None:
            raise ConfigError(
                "the mujoco_warp backend has one terrain for every world (MuJoCo Warp shares height fields)"
            )
        self._frictions = torch.as_tensor(np.asarray(variants.friction), dtype=torch.float32, device=self.device)
        self.assign_variants(torch.ones(self.num_envs, dtype=torch.bool, device=self.device),
                             torch.zeros(self.num_envs, dtype=torch.long, device=self.device))  # fmt: skip

    def assign_variants(self, env_mask: torch.Tensor, variant_ids: torch.Tensor) -> None:
        if self._frictions is None:
            raise ValueError("assign_variants before set_ground_variants: there are no variants to run on")
        friction = self._model_views["geom_friction"]
        chosen = self._frictions[variant_ids.to(self.device)]  # (N,)
        slide = torch.where(env_mask.to(self.device).unsqueeze(1), chosen.unsqueeze(1), friction[..., 0])
        friction[..., 0] = slide

    def set_dynamics_scales(self, scales: DynamicsScales) -> None:
        n, m = self.num_envs, self.model
        t = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32, device=self.device)  # noqa: E731
        gain, force = t(scales.gain), t(scales.force)
        mass = torch.ones(n, m.nbody, device=self.device) if scales.mass is None else t(scales.mass)
        for name, a, shape in (("gain", gain, (n, m.nu)), ("force", force, (n, m.nu)), ("mass", mass, (n, m.nbody))):
            if tuple(a.shape) != shape or not (torch.isfinite(a).all() and (a > 0).all()):
                raise ValueError(
                    f"dynamics scales: {name} must be positive and finite, shape {shape}, got {tuple(a.shape)}"
                )
        v, b = self._model_views, self._built
        v["actuator_gainprm"][..., 0] = b["actuator_gainprm"][..., 0] * gain
        v["actuator_biasprm"][..., 1:3] = b["actuator_biasprm"][..., 1:3] * gain.unsqueeze(-1)
        v["actuator_forcerange"].copy_(b["actuator_forcerange"] * force.unsqueeze(-1))
        v["body_mass"].copy_(b["body_mass"] * mass)
        v["body_inertia"].copy_(b["body_inertia"] * mass.unsqueeze(-1))

    def step(self, ctrl: torch.Tensor) -> torch.Tensor:
        self._ctrl.copy_(ctrl.to(self._ctrl))
        with self.wp.ScopedDevice(self.wp_device):
            for _ in range(self.substeps):
                self.mjw.step(self.mw, self.dw)
            self.mjw.forward(self.mw, self.dw)  # positions, velocities and sensors of the new state
        unstable = ~(torch.isfinite(self._qpos).all(1) & torch.isfinite(self._qvel).all(1))
        if bool(unstable.any()):  # as MuJoCo C does: a diverged world restarts from the model's defaults
            with self.wp.ScopedDevice(self.wp_device):
                self.mjw.reset_data(self.mw, self.dw, reset=self.wp.from_torch(unstable))
                self.mjw.forward(self.mw, self.dw)
        return unstable

    def state(self) -> SimState:
        v = self._views
        site_pos = v["site_xpos"][:, self.site_ids].clone()
        cvel = v["cvel"][:, self._site_body]  # (angular, linear) about the tree's centre of mass
        com = v["subtree_com"][:, self._site_root]
        sensordata = v["sensordata"].clone()
        return SimState(
            qpos=self._qpos.clone(),
            qvel=self._qvel.clone(),
            act=self._act.clone(),
            site_pos=site_pos,
            site_mat=_quat_to_mat(v["site_xquat"][:, self.site_ids]),
            site_vel=cvel[..., 3:] + torch.cross(cvel[..., :3], site_pos - com, dim=-1),
            tree_com=com.clone(),
            sensordata=sensordata,
            foot_force=sensordata[:, self._foot_adr.to(self.device)],
            muscle_length=v["actuator_length"].clone(),
            muscle_velocity=v["actuator_velocity"].clone(),
            muscle_force=v["actuator_force"].clone(),
            actuator_torque=v["qfrc_actuator"].clone(),
        )
