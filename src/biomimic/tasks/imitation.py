"""MuscleMimic-style motion tracking as a batched vector environment (`tasks/interface.py`):
one agent, the body, named after it.

    obs = task.reset()                          # {body: (N, obs)}
    result = task.step({body: actions})         # StepResult
Environments that end are reset inside `step` (reference state initialization at a random
phase); when an episode was truncated, `result.final_obs` holds the observations before that
reset, for bootstrapping the value of truncated episodes.
Actions are muscle excitations: `ctrl = clip(0.5 + 0.5 a, 0, 1)`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import torch

from biomimic.bodies import Body
from biomimic.bodies.scene import Floor, RoughTerrain, terrain_heights
from biomimic.errors import ConfigError
from biomimic.motion.library import load_motions
from biomimic.sim import Simulator
from biomimic.sim.base import EntityState, GroundVariants
from biomimic.sim.factory import Backend
from biomimic.tasks.geometry import heading_rotation, quat_to_mat, rotation_angle, to_frame
from biomimic.tasks.interface import Episodes, StepResult
from biomimic.tasks.observations import ObsLayout, concat
from biomimic.tasks.reference import ReferenceFrame, ReferenceTrajectory
from biomimic.tasks.rewards import RewardScales, RewardWeights, mean_sq, mean_sq_norm, tracking_reward
from biomimic.tasks.sampling import ClipSampler


@dataclass
class GaitOptions:
    """Walking-specific terms on top of tracking (see `tasks/gait.py` and docs/gait.md)."""

    recipe: str = "none"
    """'none': plain tracking; 'thesis': the thesis' reward, observations and termination, term by
    term; 'tracking': the tracking reward plus a forward-velocity goal, a fall termination and a
    gait-phase input."""
    goal_weight: float = 0.2
    """'tracking': weight of the velocity goal exp(-8 ((vx - vx_ref)^2 + vy^2)) against tracking."""
    effort_weight: float = 0.0
    """'tracking': subtract this times the mean squared muscle activation from the reward, a
    metabolic-cost proxy against co-contraction (0: none, as in MuscleMimic's tracking reward)."""
    angle_weight: float = 0.0
    """'tracking': weight of a gait-angle term exp(-angle_scale * mean squared error of hip
    flexion, hip adduction, knee and ankle angles, both sides, each times its
    `angle_joint_weights` factor) against tracking (0: none). The
    tracking reward's joint term averages over every joint and weighs 0.1 beside 0.6 for site
    positions, so a few degrees at the ankle or hip cost it next to nothing; this term weights
    the angles the gait study measures."""
    angle_scale: float = 40.0
    """'tracking': the `k` of the gait-angle term, rad^-2 (an 18 deg error in one knee: exp(-0.5)
    with equal factors, exp(-2) with the presets' knee factor 4)."""
    angle_joint_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """'tracking': factors on the squared errors of hip flexion, hip adduction, knee and ankle (both
    sides) in the gait-angle term's mean; (1, 1, 1, 1) weighs them alike. A larger knee factor
    makes a stance knee held straight, where the reference flexes it, cost more than the other
    angles' few degrees."""
    fall_height_fraction: float = 0.86
    """End an episode when the pelvis is below this fraction of the reference's mean pelvis height
    (the thesis' 0.8 m threshold on its model's ~0.93 m standing pelvis)."""


@dataclass
class ImitationConfig:
    body: str = "legs22"
    """Registered body name (see `biomimic bodies`)."""
    motion: str = "walk"
    """A .npz Motion, 'walk' for the body's bundled level walk, or a motion library folder
    (written by `biomimic retarget`) to train on many clips."""
    split: str = "train"
    """Which split list of a motion library to use ('train', 'test' or 'all')."""
    sampling: str = "adaptive"
    """How episodes pick a library clip: 'adaptive' (by recent failure rate) or 'uniform'."""
    start_segments: int = 1
    """Equal parts each clip's start frames are cut into, each with its own failure rate for
    adaptive sampling: with more than one, the starts a policy fails from (a phase of a walk)
    come up more often, not only the clips."""
    terrain: str = "level"
    """'level' ground, or 'rough': a seeded height field (flat for the first metres)."""
    terrain_height: float = 0.06
    """Rough terrain: largest height offset (m)."""
    terrain_seed: int = 0
    terrain_slope: float = 0.0
    """Rough terrain: optional incline after the flat start (rise per metre)."""
    ground_variants: int = 1
    """Grounds an episode draws from (domain randomization): variant k is rough ground with
    terrain seed terrain_seed + k and, with friction_range, its own friction; a full reset puts
    environment i on variant i % ground_variants, later episodes draw one at random. 1: one
    ground for all."""
    friction_range: tuple[float, ...] = ()
    """(low, high): each ground variant's sliding friction of ground and feet, drawn uniformly
    from this range; empty: the scene's 1.0."""
    follow_radius: float = 0.0
    """When > 0, the reference's horizontal position is pulled along with the body whenever its
    pelvis is further than this (m) from the reference's: the task then tracks the motion, not its
    place on the floor, so a body that walks a little slower than the reference is not pushed off
    the states it trained on over a long walk. 0: the reference stays where it is."""
    num_envs: int = 128
    backend: Backend = "mujoco_cpu"
    """Simulator backend (`sim/factory.py`)."""
    device: str = "cpu"
    """Torch device of the simulator's state and the task's tensors."""
    nthread: int = 0
    """MuJoCo threads (0: all cores)."""
    future_steps: tuple[int, ...] = (1, 4, 10)
    """Reference frames ahead (in control steps) given to the policy."""
    max_episode_steps: int = 1000
    site_deviation_threshold: float = 0.3
    """Terminate when the mean site deviation relative to the pelvis exceeds this (m). The public
    full-body config uses 1.0 for training; leg-only bodies span less, so the default is tighter."""
    root_deviation_threshold: float = 0.4
    """Terminate when the root is further than this from the reference root (m)."""
    gait: GaitOptions = field(default_factory=GaitOptions)
    """The gait study's recipes ('thesis', 'tracking'); 'none' is plain motion tracking."""
    weights: RewardWeights = field(default_factory=RewardWeights)
    scales: RewardScales = field(default_factory=RewardScales)
    seed: int = 0


def terrain_floor(terrain: str, height: float, seed: int, slope: float = 0.0) -> Floor | None:
    if terrain == "level":
        return None
    if terrain == "rough":
        return RoughTerrain(max_height=height, seed=seed, slope=slope)
    raise ConfigError(f"terrain must be 'level' or 'rough', got {terrain!r}")


# What each reference lookup reads (`ReferenceTrajectory.at`): the frame a step is scored on,
# and the frames ahead the policy sees.
STEP_FIELDS = ("qpos", "rel_site_pos", "root_site_pos", "qvel", "rel_site_vel", "site_mat")
FUTURE_FIELDS = ("qpos", "rel_site_pos", "root_site_pos")


class Frame(NamedTuple):
    root: torch.Tensor  # (N, 3)
    root_mat: torch.Tensor  # (N, 3, 3) root orientation
    heading: torch.Tensor  # (N, 3, 3) world-to-heading (yaw only)
    rel_sites: torch.Tensor  # (N, S, 3) sites relative to the root, in the heading frame


def check_imitation_config(cfg: ImitationConfig) -> None:
    """Settings with no meaning, named before a scene is compiled."""
    if cfg.num_envs < 1:
        raise ConfigError(f"num_envs must be at least 1, got {cfg.num_envs}")
    mu = cfg.friction_range
    if mu and not (len(mu) == 2 and 0 < mu[0] <= mu[1]):
        raise ConfigError(f"friction_range must be (low, high) with 0 < low <= high, got {cfg.friction_range}")
    if cfg.follow_radius < 0:
        raise ConfigError(f"follow_radius must be >= 0 (0: off), got {cfg.follow_radius}")
    if cfg.ground_variants < 1:
        raise ConfigError(f"ground_variants must be at least 1, got {cfg.ground_variants}")
    if cfg.start_segments < 1:
        raise ConfigError(f"start_segments must be at least 1, got {cfg.start_segments}")
    terrain_floor(cfg.terrain, cfg.terrain_height, cfg.terrain_seed, cfg.terrain_slope)


class ImitationTask:
    """`body`: the scene's one body, compiled on the config's ground; `sim`: the simulator over
    it, from the backend factory (`tasks.registry.make_task` builds both: a task never
    constructs its simulator)."""

    def __init__(self, cfg: ImitationConfig, body: Body, sim: Simulator):
        self.cfg = cfg  # checked by the registry (`check_imitation_config`) before it built body and sim
        floor = terrain_floor(cfg.terrain, cfg.terrain_height, cfg.terrain_seed, cfg.terrain_slope)
        self.body = body
        model = self.body.model
        self.sim = sim
        self.num_envs = self.sim.num_envs
        self.device = self.sim.device
        self.num_variants = self._set_ground_variants(floor)
        self.dt = self.sim.control_dt
        self.free_root = self.body.free_root
        self.forward_axis = torch.as_tensor(self.body.info.forward_axis, dtype=torch.float32, device=self.device)
        motions = load_motions(cfg.motion, cfg.body, cfg.split)
        self.clip_names = [m.metadata.get("name") or f"clip{i}" for i, m in enumerate(motions)]
        self.ref = ReferenceTrajectory(
            motions,
            model,
            self.body.mimic_site_ids,
            self.dt,
            self.device,
            relative=lambda root_quat, p: self._frame(root_quat, p).rel_sites,
        )
        self.entity = self.body.entity  # the one body of this scene, and its one agent
        self.agent = self.entity.name
        self.agents = (self.agent,)
        self.joint_qadr = torch.as_tensor(self.entity.joint_q, device=self.device)  # independent hinges/slides
        self.joint_vadr = torch.as_tensor(self.entity.joint_v, device=self.device)
        self.future = torch.as_tensor(cfg.future_steps, device=self.device)
        self.act_dim = self.entity.num_actuators
        self.generator = torch.Generator(device="cpu").manual_seed(cfg.seed)
        self.segments = cfg.start_segments
        self.sampler = ClipSampler(self.ref.num_clips * self.segments, cfg.sampling, generator=self.generator)
        n = self.num_envs
        self.clip = torch.zeros(n, dtype=torch.long, device=self.device)
        self.start = torch.zeros(n, dtype=torch.long, device=self.device)
        self.t = torch.zeros(n, dtype=torch.long, device=self.device)
        self.prev_action = torch.zeros(n, self.act_dim, device=self.device)
        self.prev_rel = torch.zeros(n, len(self.body.mimic_site_ids), 3, device=self.device)
        self.episode_return = torch.zeros(n, device=self.device)
        self.anchor = torch.zeros(n, 3, device=self.device)  # the reference's horizontal shift (follow_radius)
        self._setup()
        self.obs_layout: ObsLayout | None = None  # set by the first observation
        self.obs_dim = self.reset()[self.agent].shape[1]
        self.obs_layouts = {self.agent: self.obs_layout}
        self.act_dims = {self.agent: self.act_dim}

    def _set_ground_variants(self, floor: Floor | None) -> int:
        """Hand the simulator its ground variants as data (see `ground_variants`); return how many."""
        cfg = self.cfg
        if cfg.ground_variants == 1 and not cfg.friction_range:
            return 1
        rng = np.random.default_rng(cfg.seed)
        heights, friction = [], []
        for k in range(cfg.ground_variants):
            if isinstance(floor, RoughTerrain):
                heights.append(terrain_heights(self.body.model, dataclasses.replace(floor, seed=cfg.terrain_seed + k)))
            if cfg.friction_range:
                friction.append(float(rng.uniform(*cfg.friction_range)))
        variants = GroundVariants(np.stack(heights) if heights else None, np.array(friction) if friction else None)
        self.sim.set_ground_variants(variants)
        return variants.count

    def _setup(self) -> None:
        """Hook for subclasses: runs once the body, simulator and reference exist, before the first reset."""

    # --- frames ---------------------------------------------------------------------------
    def _frame(self, root_quat: torch.Tensor | None, site_pos: torch.Tensor) -> Frame:
        """Root position (its tracked site) and orientation, world-to-heading rotation and site
        positions relative to the root in that heading frame, for a batch of poses (sim or
        reference); `root_quat` is None for a body fixed to the world."""
        n = site_pos.shape[0]
        if root_quat is None:
            eye = torch.eye(3, device=self.device).expand(n, 3, 3)
            return Frame(torch.zeros(n, 3, device=self.device), eye, eye, site_pos)
        root, root_mat = site_pos[:, 0], quat_to_mat(root_quat)
        heading = heading_rotation(root_mat, self.forward_axis)
        return Frame(root, root_mat, heading, to_frame(heading, site_pos - root.unsqueeze(1)))

    # --- reset ----------------------------------------------------------------------------
    def _sample_starts(self, count: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(clip, start frame) per new episode: a clip segment from the sampler, a uniform start
        in it (leaving room for the lookahead in a clip that ends)."""
        segment = self.sampler.sample(count).to(self.device)
        clip = segment // self.segments
        span = self._start_span(clip)
        u = (segment % self.segments + torch.rand(count, generator=self.generator).to(self.device)) / self.segments
        return clip, (u * span).long().clamp_max(span - 1)

    def _start_span(self, clip: torch.Tensor) -> torch.Tensor:
        """How many frames of each clip an episode may start on."""
        length = self.ref.lengths[clip]
        return torch.where(self.ref.cyclic_clips[clip], length, (length - 1 - int(self.future.max()) - 10).clamp_min(1))

    def _start_segment(self, clip: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        """The sampler's index of the clip part an episode started in."""
        span = self._start_span(clip)
        within = (start * self.segments // span).clamp(0, self.segments - 1)
        return clip * self.segments + within

    def _reset_envs(self, ids: torch.Tensor, starts: torch.Tensor | None = None) -> None:
        if len(ids) == 0:
            return
        if starts is None:
            clip, start = self._sample_starts(len(ids))
        else:
            clip, start = torch.zeros_like(starts), starts
        frame = self.ref.at(start, clip, ("qpos", "qvel"))
        if self.num_variants > 1:
            if len(ids) == self.num_envs:  # a full reset: environment i on variant i % K
                variants = torch.arange(self.num_envs, device=self.device) % self.num_variants
            else:
                variants = torch.randint(self.num_variants, (len(ids),), generator=self.generator).to(self.device)
            self.sim.assign_variants(ids, variants)
        self.sim.reset(ids, frame.qpos, frame.qvel, None)
        self.clip[ids] = clip
        self.start[ids] = start
        self.t[ids] = 0
        self.prev_action[ids] = 0.0
        self.episode_return[ids] = 0.0
        self.anchor[ids] = 0.0
        self.prev_rel[ids] = self.ref.at(start - 1, clip, ("rel_site_pos",)).rel_site_pos

    def reset(self, starts: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Start every environment afresh: at sampled reference states, or with `starts` (one
        frame of the first clip per environment) at those, e.g. to test every phase of a walk."""
        if starts is not None:
            starts = torch.as_tensor(starts, dtype=torch.long, device=self.device)
            length = int(self.ref.lengths[0])
            if starts.shape != (self.num_envs,) or starts.min() < 0 or starts.max() >= length:
                raise ConfigError(f"starts must be {self.num_envs} frames in [0, {length}), got {starts.tolist()}")
        self._reset_envs(torch.arange(self.num_envs, device=self.device), starts)
        e = self._entity_state()
        return {self.agent: self._safe_observe(e, self._sim_frame(e))}

    def reference_qpos(self) -> torch.Tensor:
        """(N, nq) the reference pose each environment tracks now (its clip, its frame)."""
        return self.ref.at(self.start + self.t, self.clip, ("qpos",)).qpos

    def _entity_state(self) -> EntityState:
        return self.sim.state().entity(self.entity)

    def _sim_frame(self, e: EntityState) -> Frame:
        return self._frame(e.root_quat if self.free_root else None, e.site_pos)

    # --- observation ----------------------------------------------------------------------
    def _observe(self, s: EntityState, frame: Frame) -> list[tuple[str, torch.Tensor]]:
        """The observation's named terms, in order (`tasks/observations.py`)."""
        root, heading, sim_rel = frame.root, frame.heading, frame.rel_sites
        parts = []
        if self.free_root:
            gravity = -frame.root_mat[:, 2, :]  # world -z in the root frame: the third row of R, negated
            parts += [
                ("root_height", s.root_height.unsqueeze(1)),
                ("gravity_b", gravity),
                ("root_lin_vel_h", to_frame(heading, s.root_lin_vel)),
                ("root_ang_vel_b", s.root_ang_vel),
            ]
        parts += [("joint_pos", s.qpos[:, self.joint_qadr]), ("joint_vel", 0.1 * s.qvel[:, self.joint_vadr])]
        parts += [
            ("muscle_length", s.muscle_length),
            ("muscle_velocity", 0.1 * s.muscle_velocity),
            ("muscle_force", 1e-3 * s.muscle_force),
            ("muscle_activation", s.act),
        ]
        frames = self.start.unsqueeze(1) + self.t.unsqueeze(1) + self.future.unsqueeze(0)
        fut = self._anchored(self.ref.at(frames, self.clip.unsqueeze(1), FUTURE_FIELDS))  # (N, K)
        ref_root_local = to_frame(heading, fut.root_site_pos - root.unsqueeze(1))
        parts += [
            ("ref_site_pos", fut.rel_site_pos.flatten(1)),
            ("ref_site_error", (fut.rel_site_pos - sim_rel.unsqueeze(1)).flatten(1)),
            ("ref_root_pos_h", ref_root_local.flatten(1)),
            ("ref_joint_pos", fut.qpos[:, :, self.joint_qadr].flatten(1)),
            ("prev_action", self.prev_action),
        ]
        if s.foot_force.shape[1]:
            parts.append(("foot_force", torch.log1p(s.foot_force.clamp_min(0.0) / 100.0)))
        return parts

    def _safe_observe(self, s: EntityState, frame: Frame) -> torch.Tensor:
        """Observations with non-finite values zeroed: an unstable environment must not poison the batch."""
        parts = self._observe(s, frame)
        if self.obs_layout is None:
            self.obs_layout = ObsLayout.of(parts)
        return torch.nan_to_num(concat(parts), nan=0.0, posinf=0.0, neginf=0.0)

    # --- the reference's place (follow_radius) ---------------------------------------------
    def _anchored(self, ref: ReferenceFrame) -> ReferenceFrame:
        """The reference shifted by each environment's anchor (leading dims (N, ...))."""
        if not self.cfg.follow_radius or not self.free_root:
            return ref
        shift = self.anchor.view(self.num_envs, *([1] * (ref.root_site_pos.dim() - 2)), 3)
        qpos = ref.qpos.clone()
        qpos[..., ref.root_q : ref.root_q + 3] += shift
        moved = {"qpos": qpos, "root_site_pos": ref.root_site_pos + shift}
        if ref.site_pos is not None:
            moved["site_pos"] = ref.site_pos + shift.unsqueeze(-2)
        return dataclasses.replace(ref, **moved)

    def _follow(self, s: EntityState, ref: ReferenceFrame) -> ReferenceFrame:
        """Move the anchors so no pelvis is further than follow_radius from its reference's
        (horizontally), and return the reference where it now is."""
        radius = self.cfg.follow_radius
        if radius and self.free_root:
            gap = s.site_pos[:, 0, :2] - (ref.root_site_pos[:, :2] + self.anchor[:, :2])
            dist = gap.norm(dim=1, keepdim=True)
            self.anchor[:, :2] += gap * (dist - radius).clamp_min(0.0) / dist.clamp_min(1e-9)
        return self._anchored(ref)

    # --- reward and termination -----------------------------------------------------------
    def _errors(
        self, s: EntityState, frame: Frame, ref: ReferenceFrame
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor]:
        sim_rel = frame.rel_sites
        sim_rel_vel = (sim_rel - self.prev_rel) / self.dt
        self.prev_rel = sim_rel
        zero = torch.zeros(self.num_envs, device=self.device)
        errors = {
            "qpos": mean_sq(s.qpos[:, self.joint_qadr], ref.qpos[:, self.joint_qadr]),
            "qvel": mean_sq(s.qvel[:, self.joint_vadr], ref.qvel[:, self.joint_vadr]),
            "root_pos": (s.root_pos - ref.root_pos).square().sum(1) if self.free_root else zero,
            "root_vel": (s.root_lin_vel - ref.root_lin_vel).square().sum(1) if self.free_root else zero,
            "site_pos": mean_sq_norm(sim_rel, ref.rel_site_pos),
            "site_ori": rotation_angle(s.site_mat, ref.site_mat).square().mean(1),
            "site_vel": mean_sq_norm(sim_rel_vel, ref.rel_site_vel),
        }
        site_dev = (sim_rel - ref.rel_site_pos).norm(dim=-1).mean(1)
        root_dev = (s.site_pos[:, 0] - ref.root_site_pos).norm(dim=-1) if self.free_root else zero
        return errors, site_dev, root_dev

    def _reward(
        self, s: EntityState, frame: Frame, ref: ReferenceFrame, errors: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        return tracking_reward(errors, self.cfg.weights, self.cfg.scales)

    def _failed(self, s: EntityState, site_dev: torch.Tensor, root_dev: torch.Tensor) -> torch.Tensor:
        return (site_dev > self.cfg.site_deviation_threshold) | (root_dev > self.cfg.root_deviation_threshold)

    # --- step -----------------------------------------------------------------------------
    def step(self, actions: dict[str, torch.Tensor]) -> StepResult:
        ctrl = (0.5 + 0.5 * actions[self.agent]).clamp(0.0, 1.0)
        unstable = self.sim.step(ctrl)
        self.prev_action = ctrl
        self.t += 1
        s = self._entity_state()
        frame = self._sim_frame(s)
        ref = self._follow(s, self.ref.at(self.start + self.t, self.clip, STEP_FIELDS))
        errors, site_dev, root_dev = self._errors(s, frame, ref)
        reward, terms = self._reward(s, frame, ref, errors)
        failed = self._failed(s, site_dev, root_dev)
        terminated = failed | unstable
        reward = torch.where(unstable | ~torch.isfinite(reward), torch.zeros_like(reward), reward)
        truncated = ~terminated & (self.t >= self.cfg.max_episode_steps)
        clip_ends = ~self.ref.cyclic_clips[self.clip] & (
            self.start + self.t + self.future.max() >= self.ref.lengths[self.clip] - 1
        )
        truncated |= ~terminated & clip_ends
        self.episode_return += reward
        done = terminated | truncated
        # Observe once per step: before resets only when an episode was truncated (its value is
        # bootstrapped from that final observation), otherwise after them.
        final_obs = {self.agent: self._safe_observe(s, frame)} if truncated.any() else None
        metrics = {
            "joint_error_deg": torch.rad2deg(errors["qpos"].sqrt()),
            "joint_velocity_error_deg_s": torch.rad2deg(errors["qvel"].sqrt()),
            "site_error_cm": 100 * site_dev,
            "root_error_cm": 100 * root_dev,
            "muscle_activation": s.act.mean(dim=1) if s.act.shape[1] else ctrl.mean(dim=1),
        }
        episodes = Episodes(self.episode_return[done].clone(), self.t[done].clone(), truncated[done].clone())
        ids = torch.nonzero(done).flatten()
        self.sampler.update(self._start_segment(self.clip[ids], self.start[ids]), terminated[ids])
        if len(ids):
            self._reset_envs(ids)
            s = self._entity_state()
            frame = self._sim_frame(s)
        return StepResult(
            obs={self.agent: self._safe_observe(s, frame)},
            reward={self.agent: reward},
            terminated=terminated,
            truncated=truncated,
            final_obs=final_obs,
            episodes=episodes,
            terms={k: v.mean() for k, v in terms.items()},
            metrics=metrics,
            unstable=unstable.sum(),
        )
