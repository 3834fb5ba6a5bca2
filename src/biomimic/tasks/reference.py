"""A motion as batched torch tensors, looked up by frame index for many environments at once."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from biomimic.bodies.entity import free_root
from biomimic.motion.kinematics import site_poses
from biomimic.motion.motion import Motion
from biomimic.sim.base import RootViews


@dataclass
class ReferenceFrame(RootViews):
    """Reference values for a batch of (environment, frame) lookups; leading dims as the index."""

    qpos: torch.Tensor
    # The fields a lookup asked for (`ReferenceTrajectory.at(..., fields)`); the others are None.
    rel_site_pos: torch.Tensor | None = None  # relative to the root, in the reference's heading frame
    root_site_pos: torch.Tensor | None = None  # the root's tracked site (the first mimic site)
    qvel: torch.Tensor | None = None
    rel_site_vel: torch.Tensor | None = None
    site_mat: torch.Tensor | None = None
    site_pos: torch.Tensor | None = None
    root_q: int | None = None
    root_v: int | None = None


# Packed in this order, so that the fields most lookups need are a leading block of columns.
FIELDS = ("qpos", "rel_site_pos", "root_site_pos", "qvel", "rel_site_vel", "site_mat", "site_pos")


class ReferenceTrajectory:
    """Motions resampled to the control rate, with site poses and velocities precomputed.

    Several clips (a motion library) are packed into one table; a lookup names a clip and a
    frame in it. Cyclic clips are indexed past their end: frame `f` reads frame `f % T` shifted
    by `(f // T) * loop_offset`, so a 6 s walk can be tracked for as long as an episode lasts;
    other clips hold their last frame.
    """

    def __init__(
        self,
        motions: Motion | list[Motion],
        model: mujoco.MjModel,
        site_ids: np.ndarray,
        control_dt: float,
        device: torch.device,
        relative: Callable[[torch.Tensor | None, torch.Tensor], torch.Tensor],
    ):
        """`relative(root_quat, site_pos)` gives site positions relative to the root in its heading
        frame; it is applied to every frame once here, so lookups are plain indexing."""
        motions = [motions] if isinstance(motions, Motion) else list(motions)
        if not motions:
            raise ValueError("a reference needs at least one motion")
        as_t = lambda a: torch.as_tensor(a, dtype=torch.float32, device=device)  # noqa: E731
        root = free_root(model, list(range(model.njnt)))
        self.free_root = root is not None
        self.root_q, self.root_v = root if root is not None else (None, None)
        rows, lengths, cyclic, offsets = [], [], [], []
        for motion in motions:
            motion.check_body(model)
            m = motion.resample(1.0 / control_dt, model)
            rows.append(self._clip_rows(m, model, site_ids, control_dt, as_t, relative))
            lengths.append(m.num_frames)
            cyclic.append(m.cyclic)
            offsets.append(m.loop_offset if m.cyclic else np.zeros(3))
        self.num_clips = len(motions)
        self.lengths = torch.as_tensor(lengths, dtype=torch.long, device=device)
        self.first = torch.cumsum(self.lengths, 0) - self.lengths
        self.cyclic_clips = torch.as_tensor(cyclic, dtype=torch.bool, device=device)
        self.loop_offsets = as_t(np.stack(offsets))
        self._shapes = {k: rows[0][k].shape[1:] for k in FIELDS}
        self._table = torch.cat([torch.cat([r[k].reshape(r[k].shape[0], -1) for k in FIELDS], dim=1) for r in rows])
        self._any_cyclic = bool(self.cyclic_clips.any())
        self._widths = np.cumsum([self._shapes[f].numel() for f in FIELDS]).tolist()  # columns up to each field
        self._length0, self._cyclic0 = int(lengths[0]), bool(cyclic[0])

    def every_frame(self, fields: tuple[str, ...] = ("qpos",)) -> ReferenceFrame:
        """`fields` at every frame of every clip, clip after clip."""
        clip = torch.repeat_interleave(torch.arange(len(self.lengths), device=self.lengths.device), self.lengths)
        local = torch.arange(len(clip), device=clip.device) - self.first[clip]
        return self.at(local, clip, fields)

    def mean_root_height(self) -> float:
        """Mean root height over every frame of every clip: the standing height that fall
        thresholds are fractions of."""
        return float(self.every_frame().root_height.mean())

    # Single-clip views, for code that tracks one motion.
    @property
    def num_frames(self) -> int:
        return int(self.lengths[0])

    @property
    def cyclic(self) -> bool:
        return bool(self.cyclic_clips.all())

    def _clip_rows(self, m: Motion, model, site_ids, control_dt, as_t, relative) -> dict[str, torch.Tensor]:
        pos, mat = site_poses(model, m.qpos, site_ids)
        qpos, qvel = as_t(m.qpos), as_t(m.qvel)
        site_pos, site_mat = as_t(pos), as_t(mat)
        root_quat = ReferenceFrame(qpos, root_q=self.root_q).root_quat if self.free_root else None
        rel_site_pos = relative(root_quat, site_pos)
        # Velocity of the relative positions, by backward differences (wrapping if cyclic).
        prev = torch.roll(rel_site_pos, 1, dims=0)
        if not m.cyclic:
            prev[0] = rel_site_pos[0]
        root_site_pos = site_pos[:, 0] if self.free_root else torch.zeros(m.num_frames, 3, device=qpos.device)
        # One packed row per frame, so that a lookup is a single gather (this runs every step).
        return {
            "qpos": qpos,
            "qvel": qvel,
            "site_pos": site_pos,
            "site_mat": site_mat,
            "rel_site_pos": rel_site_pos,
            "rel_site_vel": (rel_site_pos - prev) / control_dt,
            "root_site_pos": root_site_pos,
        }

    def at(
        self, frame: torch.Tensor, clip: torch.Tensor | None = None, fields: tuple[str, ...] = FIELDS
    ) -> ReferenceFrame:
        """Reference values at `frame` of `clip` (broadcast to `frame`'s shape; default clip 0).
        Only `fields` are read (one gather of the leading columns that hold them); this runs
        several times every step, so a one-clip reference skips the per-clip lookups."""
        if self.num_clips == 1:
            length, cyclic, first = self._length0, self._cyclic0, 0
            local = torch.remainder(frame, length) if cyclic else frame.clamp(0, length - 1)
            laps = torch.div(frame, length, rounding_mode="floor") if cyclic else None
            offsets = self.loop_offsets[0]
        else:
            clip = torch.zeros_like(frame) if clip is None else clip.expand_as(frame)
            length = self.lengths[clip]
            cyclic = self.cyclic_clips[clip]
            local = torch.where(cyclic, torch.remainder(frame, length), torch.minimum(frame.clamp_min(0), length - 1))
            laps = None
            if self._any_cyclic:
                laps = torch.where(cyclic, torch.div(frame, length, rounding_mode="floor"), torch.zeros_like(frame))
            first, offsets = self.first[clip], self.loop_offsets[clip]
        last = max(FIELDS.index(f) for f in fields)
        rows = self._table[:, : self._widths[last]][first + local]
        out, col = {}, 0
        for name in FIELDS[: last + 1]:
            shape = self._shapes[name]
            if name in fields or name == "qpos":
                out[name] = rows[..., col : col + shape.numel()].reshape(frame.shape + shape)
            col += shape.numel()
        if self.free_root and laps is not None:
            shift = laps.unsqueeze(-1) * offsets
            r = self.root_q
            out["qpos"] = out["qpos"] + torch.nn.functional.pad(shift, (r, out["qpos"].shape[-1] - r - 3))
            for name, moved in (("site_pos", shift.unsqueeze(-2)), ("root_site_pos", shift)):
                if name in out:
                    out[name] = out[name] + moved
        return ReferenceFrame(**out, root_q=self.root_q, root_v=self.root_v)
