"""A motion as batched torch tensors, looked up by frame index for many environments at once."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from biomimic.motion.kinematics import site_poses
from biomimic.motion.motion import Motion


@dataclass
class ReferenceFrame:
    """Reference values for a batch of (environment, frame) lookups; leading dims as the index."""

    qpos: torch.Tensor
    qvel: torch.Tensor
    site_pos: torch.Tensor
    site_mat: torch.Tensor
    site_vel: torch.Tensor


class ReferenceTrajectory:
    """A motion resampled to the control rate, with site poses and velocities precomputed.

    Cyclic motions are indexed past their end: frame `f` reads frame `f % T` shifted by
    `(f // T) * loop_offset`, so a 6 s walk can be tracked for as long as an episode lasts.
    """

    def __init__(self, motion: Motion, model: mujoco.MjModel, site_ids: np.ndarray, control_dt: float,
                 device: torch.device):
        motion.check_body(model)
        m = motion.resample(1.0 / control_dt, model)
        pos, mat = site_poses(model, m.qpos, site_ids)
        if m.cyclic:
            nxt = np.concatenate([pos[1:], pos[:1] + m.loop_offset])
        else:
            nxt = np.concatenate([pos[1:], pos[-1:]])
        vel = (nxt - pos) / control_dt
        as_t = lambda a: torch.as_tensor(a, dtype=torch.float32, device=device)  # noqa: E731
        self.num_frames = m.num_frames
        self.cyclic = m.cyclic
        self.free_root = model.njnt > 0 and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
        self.qpos, self.qvel = as_t(m.qpos), as_t(m.qvel)
        self.site_pos, self.site_mat, self.site_vel = as_t(pos), as_t(mat), as_t(vel)
        self.loop_offset = as_t(m.loop_offset if m.cyclic else np.zeros(3))
        self.motion = m

    def at(self, frame: torch.Tensor) -> ReferenceFrame:
        if self.cyclic:
            index = torch.remainder(frame, self.num_frames)
            shift = torch.div(frame, self.num_frames, rounding_mode="floor").unsqueeze(-1) * self.loop_offset
        else:
            index = frame.clamp(0, self.num_frames - 1)
            shift = torch.zeros(frame.shape + (3,), device=frame.device)
        qpos = self.qpos[index]
        if self.free_root:
            qpos = torch.cat([qpos[..., :3] + shift, qpos[..., 3:]], dim=-1)
        return ReferenceFrame(
            qpos=qpos,
            qvel=self.qvel[index],
            site_pos=self.site_pos[index] + shift.unsqueeze(-2),
            site_mat=self.site_mat[index],
            site_vel=self.site_vel[index],
        )
