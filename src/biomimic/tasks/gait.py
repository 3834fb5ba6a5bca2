"""The gait study's walking task on a tracking base: two recipes selected by `GaitOptions.recipe`.

`thesis` reproduces the thesis term by term: total = cross * (0.4 goal + 0.6 imitation) with
goal = exp(-8 ((vx - vx_ref)^2 + vz^2)) and imitation = 0.75 exp(-2 sum pos_err^2) +
0.25 exp(-0.1 sum vel_err^2) over 11 coordinates (hip flexion and adduction, knee flexion, ankle
dorsiflexion on both sides; pelvis tilt, obliquity and rotation); crossing feet halve the total;
a knee more than 0.4 rad from the reference halves the imitation term; an episode ends when the
pelvis drops below the fall height. Observations are the thesis' kind: pelvis state, joint
state, body positions and velocities, and the reference pose and velocity of the current step
(no muscle state, no look-ahead).

`tracking` keeps the MuscleMimic tracking reward and observations and adds what a robust gait
needs: a forward-velocity goal (so the body keeps walking when it falls behind the reference
rather than hurrying back onto it), the same fall termination on top of the tracking
terminations, and the gait phase (sin, cos) as input, so the policy knows where in the cycle
the reference is even when it has drifted from it.
"""

from __future__ import annotations

import torch

from biomimic.bodies import Body
from biomimic.errors import ConfigError
from biomimic.sim import Simulator
from biomimic.sim.base import EntityState
from biomimic.tasks.geometry import to_frame
from biomimic.tasks.imitation import Frame, ImitationConfig, ImitationTask
from biomimic.tasks.reference import ReferenceFrame

THESIS_JOINTS = tuple(f"{j}_{s}" for s in "rl" for j in ("hip_flexion", "hip_adduction", "knee_angle", "ankle_angle"))
RECIPES = ("thesis", "tracking")


def quat_error(q_sim: torch.Tensor, q_ref: torch.Tensor) -> torch.Tensor:
    """(N, 3) rotation vector of q_ref^-1 q_sim (w, x, y, z): the orientation error in the
    reference's frame; its components are tilt/obliquity/rotation errors for small angles."""
    w1, v1 = q_ref[:, :1], -q_ref[:, 1:]
    w2, v2 = q_sim[:, :1], q_sim[:, 1:]
    w = w1 * w2 - (v1 * v2).sum(1, keepdim=True)
    v = w1 * v2 + w2 * v1 + torch.cross(v1, v2, dim=1)
    v = torch.where(w < 0, -v, v)
    return 2.0 * torch.atan2(v.norm(dim=1, keepdim=True), w.abs()) * torch.nn.functional.normalize(v, dim=1)


class GaitTask(ImitationTask):
    def __init__(self, cfg: ImitationConfig, body: Body, sim: Simulator):
        if cfg.gait.recipe not in RECIPES:
            raise ConfigError(f"gait recipe must be one of {RECIPES}, got {cfg.gait.recipe!r}")
        g = cfg.gait
        if g.goal_weight < 0 or g.angle_weight < 0 or g.goal_weight + g.angle_weight > 1:
            raise ConfigError(
                f"gait goal_weight and angle_weight must be >= 0 with a sum <= 1, got {g.goal_weight}, {g.angle_weight}"
            )
        if g.effort_weight < 0 or g.angle_scale <= 0:
            raise ConfigError(
                f"gait effort_weight must be >= 0 and angle_scale > 0, got {g.effort_weight}, {g.angle_scale}"
            )
        if len(g.angle_joint_weights) != 4 or min(g.angle_joint_weights) < 0:
            raise ConfigError(
                f"gait angle_joint_weights must be 4 factors >= 0 (hip flexion, hip adduction, knee, ankle), "
                f"got {tuple(g.angle_joint_weights)}"
            )
        self.recipe = cfg.gait.recipe
        self._prev_root_vel = None
        super().__init__(cfg, body, sim)

    def _setup(self) -> None:
        """Indices and constants, once the body and reference exist."""
        names = self.entity.joint_names
        missing = [n for n in THESIS_JOINTS if n not in names]
        if missing:
            raise ConfigError(f"the gait task needs the joints {missing}, which body {self.cfg.body!r} lacks")
        cols = [names.index(n) for n in THESIS_JOINTS]
        self.thesis_qadr = torch.as_tensor(self.entity.joint_q[cols], device=self.device)
        self.thesis_vadr = torch.as_tensor(self.entity.joint_v[cols], device=self.device)
        self.knee_cols = torch.as_tensor([THESIS_JOINTS.index(f"knee_angle_{s}") for s in "rl"], device=self.device)
        # THESIS_JOINTS lists the four joints of the right side, then of the left.
        self.angle_factors = torch.tensor(self.cfg.gait.angle_joint_weights, device=self.device).repeat(2)
        names = [n for n, _ in self.body.info.mimic_sites]
        self.ankle = (names.index("mimic_ankle_r"), names.index("mimic_ankle_l"))
        # Velocities and sites are compared in the heading frame, where forward is +x, left +y.
        self.heading_forward = torch.tensor([1.0, 0.0, 0.0], device=self.device)
        self.heading_left = torch.tensor([0.0, 1.0, 0.0], device=self.device)
        self.fall_height = self.cfg.gait.fall_height_fraction * self.ref.mean_root_height()

    def reset(self, starts: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        self._prev_root_vel = None
        return super().reset(starts)

    # --- observations ----------------------------------------------------------------------
    def _observe(self, s: EntityState, frame: Frame) -> list[tuple[str, torch.Tensor]]:
        phase_frame = self.start + self.t
        length = self.ref.lengths[self.clip]
        phase = 2 * torch.pi * torch.remainder(phase_frame, length).float() / length.float()
        cycle = torch.stack([torch.sin(phase), torch.cos(phase)], dim=1)
        if self.recipe == "tracking":
            return [*super()._observe(s, frame), ("gait_phase", cycle)]
        heading = frame.heading
        root_vel = to_frame(heading, s.root_lin_vel)
        prev = self._prev_root_vel if self._prev_root_vel is not None else root_vel
        self._prev_root_vel = root_vel
        ref = self.ref.at(phase_frame, self.clip)
        rel_vel = to_frame(heading, s.site_vel - s.root_lin_vel[:, None])
        return [
            ("root_height", s.root_height.unsqueeze(1)),
            ("gravity_b", -frame.root_mat[:, 2, :]),
            ("root_lin_vel_h", root_vel),
            ("root_ang_vel_b", s.root_ang_vel),
            ("root_lin_acc_h", (root_vel - prev) / self.dt),  # pelvis acceleration
            ("joint_pos", s.qpos[:, self.joint_qadr]),
            ("joint_vel", 0.1 * s.qvel[:, self.joint_vadr]),
            ("site_pos", frame.rel_sites.flatten(1)),
            ("site_vel", 0.1 * rel_vel.flatten(1)),
            ("ref_gait_angles", ref.qpos[:, self.thesis_qadr]),
            ("ref_gait_angle_vel", 0.1 * ref.qvel[:, self.thesis_vadr]),
            ("ref_pelvis_orientation_error", quat_error(s.root_quat, ref.root_quat)),
        ]

    # --- reward and termination ------------------------------------------------------------
    def _velocity_goal(self, s: EntityState, frame: Frame, ref: ReferenceFrame) -> torch.Tensor:
        v = to_frame(frame.heading, s.root_lin_vel)
        v_ref = to_frame(frame.heading, ref.root_lin_vel)
        forward_err = (v - v_ref) @ self.heading_forward
        sideways = v @ self.heading_left
        return torch.exp(-8.0 * (forward_err.square() + sideways.square()))

    def _angle_error(self, s: EntityState, ref: ReferenceFrame) -> torch.Tensor:
        """(N, 8) error of the thesis' gait joint angles (both recipes score them)."""
        return s.qpos[:, self.thesis_qadr] - ref.qpos[:, self.thesis_qadr]

    def _feet_crossed(self, frame: Frame) -> torch.Tensor:
        lateral = frame.rel_sites[:, list(self.ankle)] @ self.heading_left  # (N, 2: right, left)
        return lateral[:, 1] < lateral[:, 0]

    def _reward(self, s, frame, ref, errors):
        goal = self._velocity_goal(s, frame, ref)
        if self.recipe == "tracking":
            tracking, terms = super()._reward(s, frame, ref, errors)
            g = self.cfg.gait
            total = (1 - g.goal_weight - g.angle_weight) * tracking + g.goal_weight * goal
            terms = {**terms, "goal": goal}
            if g.angle_weight > 0:  # a metrics column only for runs that use it
                weighted = self._angle_error(s, ref).square() * self.angle_factors
                terms["angles"] = torch.exp(-g.angle_scale * weighted.mean(1))
                total = total + g.angle_weight * terms["angles"]
            if g.effort_weight > 0:
                terms["effort"] = s.act.square().mean(dim=1)
                total = total - g.effort_weight * terms["effort"]
            return total, terms
        pos_err = self._angle_error(s, ref)
        vel_err = s.qvel[:, self.thesis_vadr] - ref.qvel[:, self.thesis_vadr]
        pelvis_err = quat_error(s.root_quat, ref.root_quat)
        pelvis_vel_err = s.root_ang_vel - ref.root_ang_vel
        pos = pos_err.square().sum(1) + pelvis_err.square().sum(1)
        vel = vel_err.square().sum(1) + pelvis_vel_err.square().sum(1)
        imitation = 0.75 * torch.exp(-2.0 * pos) + 0.25 * torch.exp(-0.1 * vel)
        knee_off = (pos_err[:, self.knee_cols].abs() > 0.4).float().sum(1)
        imitation = imitation * 0.5**knee_off
        cross = torch.where(self._feet_crossed(frame), 0.5, 1.0)
        total = cross * (0.4 * goal + 0.6 * imitation)
        return total, {"goal": goal, "imitation": imitation, "feet_crossed": (cross < 1).float()}

    def _failed(self, s: EntityState, site_dev: torch.Tensor, root_dev: torch.Tensor) -> torch.Tensor:
        fell = s.root_height < self.fall_height
        if self.recipe == "thesis":
            return fell
        return fell | super()._failed(s, site_dev, root_dev)
