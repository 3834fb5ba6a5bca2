"""A motion as batched torch tensors, looked up by frame index for many environments at once."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from biomimic.bodies.registry import has_free_root
from biomimic.motion.kinematics import site_poses
from biomimic.motion.motion import Motion


@dataclass
class ReferenceFrame:
    """Reference values for a batch of (environment, frame) lookups; leading dims as the index."""

    qpos: torch.Tensor
    qvel: torch.Tensor
    site_pos: torch.Tensor
    site_mat: torch.Tensor
    rel_site_pos: torch.Tensor  # relative to the root, in the reference's heading frame
    rel_site_vel: torch.Tensor
    root_pos: torch.Tensor


class ReferenceTrajectory:
    """A motion resampled to the control rate, with site poses and velocities precomputed.

    Cyclic motions are indexed past their end: frame `f` reads frame `f % T` shifted by
    `(f // T) * loop_offset`, so a 6 s walk can be tracked for as long as an episode lasts.
    """

    def __init__(
        self,
        motion: Motion,
        model: mujoco.MjModel,
        site_ids: np.ndarray,
        control_dt: float,
        device: torch.device,
        relative: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    ):
        """`relative(qpos, site_pos)` gives site positions relative to the root in its heading
        frame; it is applied to every frame once here, so lookups are plain indexing."""
        motion.check_body(model)
        m = motion.resample(1.0 / control_dt, model)
        pos, mat = site_poses(model, m.qpos, site_ids)
        as_t = lambda a: torch.as_tensor(a, dtype=torch.float32, device=device)  # noqa: E731
        self.num_frames = m.num_frames
        self.cyclic = m.cyclic
        self.free_root = has_free_root(model)
        self.qpos, self.qvel = as_t(m.qpos), as_t(m.qvel)
        self.site_pos, self.site_mat = as_t(pos), as_t(mat)
        self.rel_site_pos = relative(self.qpos, self.site_pos)
        # Velocity of the relative positions, by backward differences (wrapping if cyclic).
        prev = torch.roll(self.rel_site_pos, 1, dims=0)
        if not self.cyclic:
            prev[0] = self.rel_site_pos[0]
        self.rel_site_vel = (self.rel_site_pos - prev) / control_dt
        self.root_pos = self.site_pos[:, 0] if self.free_root else torch.zeros(self.num_frames, 3, device=device)
        self.loop_offset = as_t(m.loop_offset if m.cyclic else np.zeros(3))
        # One packed row per frame, so that a lookup is a single gather (this runs every step).
        fields = {
            "qpos": self.qpos,
            "qvel": self.qvel,
            "site_pos": self.site_pos,
            "site_mat": self.site_mat,
            "rel_site_pos": self.rel_site_pos,
            "rel_site_vel": self.rel_site_vel,
            "root_pos": self.root_pos,
        }
        self._shapes = {k: v.shape[1:] for k, v in fields.items()}
        self._table = torch.cat([v.reshape(self.num_frames, -1) for v in fields.values()], dim=1)

    def at(self, frame: torch.Tensor) -> ReferenceFrame:
        if self.cyclic:
            index = torch.remainder(frame, self.num_frames)
        else:
            index = frame.clamp(0, self.num_frames - 1)
        rows = self._table[index]
        out, col = {}, 0
        for name, shape in self._shapes.items():
            width = shape.numel()
            out[name] = rows[..., col : col + width].reshape(frame.shape + shape)
            col += width
        if self.cyclic and self.free_root:
            shift = torch.div(frame, self.num_frames, rounding_mode="floor").unsqueeze(-1) * self.loop_offset
            out["qpos"] = torch.cat([out["qpos"][..., :3] + shift, out["qpos"][..., 3:]], dim=-1)
            out["site_pos"] = out["site_pos"] + shift.unsqueeze(-2)
            out["root_pos"] = out["root_pos"] + shift
        return ReferenceFrame(**out)
