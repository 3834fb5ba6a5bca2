"""The gait study's walking recipes on the tracking terms (docs/gait.md).

`thesis` reproduces the thesis term by term: total = cross * (0.4 goal + 0.6 imitation) with
goal = exp(-8 ((vx - vx_ref)^2 + vy^2)) and imitation = 0.75 exp(-2 sum pos_err^2) +
0.25 exp(-0.1 sum vel_err^2) over 11 coordinates (hip flexion and adduction, knee flexion, ankle
dorsiflexion on both sides; pelvis tilt, obliquity and rotation); crossing feet halve the total;
a knee more than 0.4 rad from the reference halves the imitation term; an episode ends when the
pelvis drops below the fall height. Observations are the thesis' kind: pelvis state, joint
state, body positions and velocities, and the reference pose and velocity of the current step
(no muscle state, no look-ahead).

`gait-tracking` keeps the MuscleMimic tracking reward and observations and adds what a robust
gait needs: a forward-velocity goal (so the body keeps walking when it falls behind the
reference rather than hurrying back onto it), the same fall termination on top of the tracking
terminations, and the gait phase (sin, cos) as input, so the policy knows where in the cycle the
reference is even when it has drifted from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import torch

import biomimic.tasks.recipes.tracking as tr
from biomimic.errors import ConfigError
from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.geometry import quat_to_mat, to_frame
from biomimic.tasks.terms import DoneTerm, ObsTerm, Recipe, RewardFactor, RewardTerm, StepContext

THESIS_JOINTS = tuple(f"{j}_{s}" for s in "rl" for j in ("hip_flexion", "hip_adduction", "knee_angle", "ankle_angle"))


@dataclass
class GaitOptions:
    """Walking-specific terms on top of tracking."""

    goal_weight: float = 0.2
    """'gait-tracking': weight of the velocity goal exp(-8 ((vx - vx_ref)^2 + vy^2)) against tracking."""
    effort_weight: float = 0.0
    """'gait-tracking': subtract this times the mean squared muscle activation from the reward, a
    metabolic-cost proxy against co-contraction (0: none, as in MuscleMimic's tracking reward)."""
    angle_weight: float = 0.0
    """'gait-tracking': weight of a gait-angle term exp(-angle_scale * mean squared error of hip
    flexion, hip adduction, knee and ankle angles, both sides, each times its
    `angle_joint_weights` factor) against tracking (0: none). The tracking reward's joint term
    averages over every joint and weighs 0.1 beside 0.6 for site positions, so a few degrees at
    the ankle or hip cost it next to nothing; this term weights the angles the gait study measures."""
    angle_scale: float = 40.0
    """'gait-tracking': the `k` of the gait-angle term, rad^-2 (an 18 deg error in one knee:
    exp(-0.5) with equal factors, exp(-2) with the presets' knee factor 4)."""
    angle_joint_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """'gait-tracking': factors on the squared errors of hip flexion, hip adduction, knee and ankle
    (both sides) in the gait-angle term's mean; (1, 1, 1, 1) weighs them alike. A larger knee
    factor makes a stance knee held straight, where the reference flexes it, cost more than the
    other angles' few degrees."""
    bounce_weight: float = 0.0
    """'gait-tracking': subtract this times the squared vertical pelvis acceleration over the last
    control step, in g, from the reward (0: none). A body that bounces leaves the ground (its
    pelvis falls at g) and lands again several times per stance; people's pelvis stays within
    about 0.3 g, where the term costs next to nothing."""
    max_heading_deg: float = 0.0
    """'gait-tracking': end an episode when the pelvis faces more than this many degrees from the
    reference's heading (0: never). The tracking terms read the body in its own heading frame and
    the reference follows it, so without this nothing in training objects to a slow turn away
    from the walking direction (the gait evaluation fails an episode at 45 degrees)."""
    fall_height_fraction: float = 0.86
    """End an episode when the pelvis is below this fraction of the reference's mean pelvis height
    (the thesis' 0.8 m threshold on its model's ~0.93 m standing pelvis)."""


@dataclass
class GaitConfig(ImitationConfig):
    RECIPES: ClassVar[tuple[str, ...]] = ("gait-tracking", "thesis")

    recipe: str = "gait-tracking"
    gait: GaitOptions = field(default_factory=GaitOptions)


def check_gait_options(g: GaitOptions) -> None:
    if g.goal_weight < 0 or g.angle_weight < 0 or g.goal_weight + g.angle_weight > 1:
        raise ConfigError(
            f"gait goal_weight and angle_weight must be >= 0 with a sum <= 1, got {g.goal_weight}, {g.angle_weight}"
        )
    if g.effort_weight < 0 or g.bounce_weight < 0 or g.angle_scale <= 0 or not 0 <= g.max_heading_deg < 180:
        raise ConfigError(
            f"gait effort_weight and bounce_weight must be >= 0, angle_scale > 0 and max_heading_deg in [0, 180), "
            f"got {g.effort_weight}, {g.bounce_weight}, {g.angle_scale}, {g.max_heading_deg}"
        )
    if len(g.angle_joint_weights) != 4 or min(g.angle_joint_weights) < 0:
        raise ConfigError(
            f"gait angle_joint_weights must be 4 factors >= 0 (hip flexion, hip adduction, knee, ankle), "
            f"got {tuple(g.angle_joint_weights)}"
        )


def quat_error(q_sim: torch.Tensor, q_ref: torch.Tensor) -> torch.Tensor:
    """(N, 3) rotation vector of q_ref^-1 q_sim (w, x, y, z): the orientation error in the
    reference's frame; its components are tilt/obliquity/rotation errors for small angles."""
    w1, v1 = q_ref[:, :1], -q_ref[:, 1:]
    w2, v2 = q_sim[:, :1], q_sim[:, 1:]
    w = w1 * w2 - (v1 * v2).sum(1, keepdim=True)
    v = w1 * v2 + w2 * v1 + torch.cross(v1, v2, dim=1)
    v = torch.where(w < 0, -v, v)
    return 2.0 * torch.atan2(v.norm(dim=1, keepdim=True), w.abs()) * torch.nn.functional.normalize(v, dim=1)


# --- terms ------------------------------------------------------------------------------------


def gait_phase(ctx: StepContext) -> torch.Tensor:
    return torch.stack([torch.sin(ctx.phase), torch.cos(ctx.phase)], dim=1)


def velocity_goal(ctx: StepContext) -> torch.Tensor:
    """exp(-8 (forward speed error^2 + sideways speed^2)), both in the body's heading frame
    (forward: +x, left: +y)."""
    v = to_frame(ctx.frame.heading, ctx.state.root_lin_vel)
    v_ref = to_frame(ctx.frame.heading, ctx.ref.root_lin_vel)
    forward_err = v[:, 0] - v_ref[:, 0]
    return torch.exp(-8.0 * (forward_err.square() + v[:, 1].square()))


def gait_angles(ctx: StepContext, qadr: torch.Tensor, factors: torch.Tensor, scale: float) -> torch.Tensor:
    """exp(-scale * weighted mean squared error of the gait joint angles)."""
    err = ctx.state.qpos[:, qadr] - ctx.ref.qpos[:, qadr]
    return torch.exp(-scale * (err.square() * factors).mean(1))


def effort(ctx: StepContext) -> torch.Tensor:
    return ctx.state.act.square().mean(dim=1)


def bounce(ctx: StepContext, g: float = 9.81) -> torch.Tensor:
    """Squared vertical pelvis acceleration over the last step, in g."""
    return (root_lin_acc_h(ctx)[:, 2] / g).square()


def fell(ctx: StepContext, height: float) -> torch.Tensor:
    return ctx.state.root_height < height


def turned(ctx: StepContext, max_rad: float) -> torch.Tensor:
    """The pelvis turned more than `max_rad` about the vertical from the reference's pelvis (the
    yaw of their world-frame relative rotation)."""
    rel = quat_to_mat(ctx.state.root_quat) @ quat_to_mat(ctx.ref.root_quat).transpose(-1, -2)
    return torch.atan2(rel[:, 1, 0], rel[:, 0, 0]).abs() > max_rad


def feet_crossed(ctx: StepContext, ankles: tuple[int, int]) -> torch.Tensor:
    """The left ankle right of the right one (heading frame)."""
    lateral = ctx.frame.rel_sites[:, list(ankles), 1]  # (N, 2: right, left)
    return lateral[:, 1] < lateral[:, 0]


def thesis_imitation(ctx: StepContext, qadr: torch.Tensor, vadr: torch.Tensor, knees: torch.Tensor) -> torch.Tensor:
    s, ref = ctx.state, ctx.ref
    pos_err = s.qpos[:, qadr] - ref.qpos[:, qadr]
    vel_err = s.qvel[:, vadr] - ref.qvel[:, vadr]
    pos = pos_err.square().sum(1) + quat_error(s.root_quat, ref.root_quat).square().sum(1)
    vel = vel_err.square().sum(1) + (s.root_ang_vel - ref.root_ang_vel).square().sum(1)
    imitation = 0.75 * torch.exp(-2.0 * pos) + 0.25 * torch.exp(-0.1 * vel)
    return imitation * 0.5 ** (pos_err[:, knees].abs() > 0.4).float().sum(1)


def root_lin_acc_h(ctx: StepContext) -> torch.Tensor:
    """The pelvis' acceleration over the last step, heading frame (0 on an episode's first step)."""
    return to_frame(ctx.frame.heading, (ctx.state.root_lin_vel - ctx.prev_root_vel) / ctx.dt)


def site_pos(ctx: StepContext) -> torch.Tensor:
    return ctx.frame.rel_sites.flatten(1)


def site_vel(ctx: StepContext, scale: float = 0.1) -> torch.Tensor:
    s = ctx.state
    return scale * to_frame(ctx.frame.heading, s.site_vel - s.root_lin_vel[:, None]).flatten(1)


def ref_gait_angles(ctx: StepContext, qadr: torch.Tensor) -> torch.Tensor:
    return ctx.ref.qpos[:, qadr]


def ref_gait_angle_vel(ctx: StepContext, vadr: torch.Tensor, scale: float = 0.1) -> torch.Tensor:
    return scale * ctx.ref.qvel[:, vadr]


def ref_pelvis_orientation_error(ctx: StepContext) -> torch.Tensor:
    return quat_error(ctx.state.root_quat, ctx.ref.root_quat)


# --- recipes ----------------------------------------------------------------------------------


def _gait_indices(setup) -> dict[str, torch.Tensor]:
    names = setup.entity.joint_names
    missing = [n for n in THESIS_JOINTS if n not in names]
    if missing:
        raise ConfigError(f"the gait recipes need the joints {missing}, which body {setup.body_name!r} lacks")
    cols = [names.index(n) for n in THESIS_JOINTS]
    device = setup.device
    return {
        "qadr": torch.as_tensor(setup.entity.joint_q[cols], device=device),
        "vadr": torch.as_tensor(setup.entity.joint_v[cols], device=device),
        "knees": torch.as_tensor([THESIS_JOINTS.index(f"knee_angle_{s}") for s in "rl"], device=device),
    }


def _ankles(setup) -> tuple[int, int]:
    sites = setup.site_names
    return sites.index("mimic_ankle_r"), sites.index("mimic_ankle_l")


def _fall(cfg: GaitConfig, setup) -> DoneTerm:
    return DoneTerm("fell", fell, {"height": cfg.gait.fall_height_fraction * setup.ref.mean_root_height()})


def gait_tracking_recipe(cfg: GaitConfig, setup) -> Recipe:
    g = cfg.gait
    check_gait_options(g)
    idx = _gait_indices(setup)
    rewards = tr.tracking_rewards(cfg, share=1 - g.goal_weight - g.angle_weight)
    rewards.append(RewardTerm("goal", velocity_goal, g.goal_weight))
    if g.angle_weight > 0:  # a metrics column only for runs that use it
        # THESIS_JOINTS lists the four joints of the right side, then of the left.
        factors = torch.tensor(g.angle_joint_weights, device=setup.device).repeat(2)
        params = {"qadr": idx["qadr"], "factors": factors, "scale": g.angle_scale}
        rewards.append(RewardTerm("angles", gait_angles, g.angle_weight, params))
    if g.effort_weight > 0:
        rewards.append(RewardTerm("effort", effort, -g.effort_weight))
    if g.bounce_weight > 0:
        rewards.append(RewardTerm("bounce", bounce, -g.bounce_weight))
    observations = tr.tracking_observations(setup.free_root, setup.foot_sensors)
    terminations = [_fall(cfg, setup), *tr.deviation_terminations(cfg)]
    if g.max_heading_deg > 0:
        terminations.append(DoneTerm("turned", turned, {"max_rad": math.radians(g.max_heading_deg)}))
    return Recipe(
        observations=(*observations, ObsTerm("gait_phase", gait_phase, "half_cycle")),
        rewards=tuple(rewards),
        terminations=tuple(terminations),
    )


def thesis_recipe(cfg: GaitConfig, setup) -> Recipe:
    idx = _gait_indices(setup)
    observations = (
        ObsTerm("root_height", tr.root_height, "scalar"),
        ObsTerm("gravity_b", tr.gravity_b, "vectors"),
        ObsTerm("root_lin_vel_h", tr.root_lin_vel_h, "heading_vectors"),
        ObsTerm("root_ang_vel_b", tr.root_ang_vel_b, "pseudo_vectors"),
        ObsTerm("root_lin_acc_h", root_lin_acc_h, "heading_vectors"),
        ObsTerm("joint_pos", tr.joint_pos, "joints"),
        ObsTerm("joint_vel", tr.joint_vel, "joints"),
        ObsTerm("site_pos", site_pos, "sites"),
        ObsTerm("site_vel", site_vel, "sites"),
        ObsTerm("ref_gait_angles", ref_gait_angles, params={"qadr": idx["qadr"]}),
        ObsTerm("ref_gait_angle_vel", ref_gait_angle_vel, params={"vadr": idx["vadr"]}),
        ObsTerm("ref_pelvis_orientation_error", ref_pelvis_orientation_error),
    )
    return Recipe(
        observations=observations,
        rewards=(RewardTerm("goal", velocity_goal, 0.4), RewardTerm("imitation", thesis_imitation, 0.6, idx)),
        terminations=(_fall(cfg, setup),),
        factors=(RewardFactor("feet_crossed", feet_crossed, 0.5, {"ankles": _ankles(setup)}),),
    )
