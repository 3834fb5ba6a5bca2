"""Motion tracking as a batched vector environment (`tasks/interface.py`): one agent, the body,
named after it; what it observes, is rewarded for and fails by is its recipe's term lists
(`tasks/recipes/`). This class holds what every recipe shares: episodes over a reference, clip
and start sampling, ground variants, the reference's place (`follow_radius`) and resets.

    obs = task.reset()                          # {body: (N, obs)}
    result = task.step({body: actions})         # StepResult
Environments that end are reset inside `step` (reference state initialization at a sampled
phase), through masks: the step's tensors keep their shapes and nothing is read back to the
host. `result.final_obs` holds the observations before those resets, for bootstrapping the
value of truncated episodes.
Actions become controls by the config's `action_mode` (`tasks/actions.py`): across each
actuator's range, or (PD bodies) as corrections to the reference's joint angles.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from biomimic.bodies import Body
from biomimic.bodies.scene import RoughTerrain, terrain_heights
from biomimic.motion.motion import Motion
from biomimic.sim import Simulator
from biomimic.sim.base import EntityState, GroundVariants
from biomimic.tasks.actions import action_map
from biomimic.tasks.config import ImitationConfig, terrain_floor
from biomimic.tasks.interface import Episodes, LazyObs, StepResult
from biomimic.tasks.observations import ObsLayout, concat
from biomimic.tasks.recipes import RecipeSetup, build_recipe
from biomimic.tasks.reference import ReferenceFrame, ReferenceTrajectory
from biomimic.tasks.sampling import ClipSampler, checked_starts
from biomimic.tasks.terms import STEP_FIELDS, BodyIndex, Frame, StepContext, root_frame


class ImitationTask:
    """`body`: the scene's one body, compiled on the config's ground; `sim`: the simulator over
    it, from the backend factory; `motions`: the config's clips as that scene places them (a seated
    clip on its own patch, `motion.seat.lay_out`). `tasks.registry.make_task` builds all three: a
    task never constructs its simulator."""

    def __init__(self, cfg: ImitationConfig, body: Body, sim: Simulator, motions: list[Motion]):
        self.cfg = cfg  # checked by the registry (`check_imitation_config`) before it built body and sim
        self.body = body
        self.sim = sim
        self.num_envs = self.sim.num_envs
        self.device = self.sim.device
        self.num_variants = self._set_ground_variants()
        self.dt = self.sim.control_dt
        self.free_root = self.body.free_root
        self.forward_axis = torch.as_tensor(self.body.info.forward_axis, dtype=torch.float32, device=self.device)
        self.clip_names = [m.metadata.get("name") or f"clip{i}" for i, m in enumerate(motions)]
        self.ref = ReferenceTrajectory(
            motions,
            body.model,
            body.mimic_site_ids,
            self.dt,
            self.device,
            relative=lambda root_quat, p: root_frame(root_quat, p, self.forward_axis).rel_sites,
        )
        self.entity = self.body.entity  # the one body of this scene, and its one agent
        self.model = body.model  # the compiled world, as a viewer draws it
        self.root_qpos = [] if self.entity.root_q is None else [self.entity.root_q]  # each free root's x column
        self.agent = self.entity.name
        self.agents = (self.agent,)
        self.index = BodyIndex(
            joint_q=torch.as_tensor(self.entity.joint_q, device=self.device),  # independent hinges/slides
            joint_v=torch.as_tensor(self.entity.joint_v, device=self.device),
            free_root=self.free_root,
        )
        self.recipe = build_recipe(
            cfg,
            RecipeSetup(
                body_name=cfg.body,
                entity=self.entity,
                free_root=self.free_root,
                site_names=[n for n, _ in body.info.mimic_sites],
                foot_sensors=len(body.foot_sensor_adr),
                ref=self.ref,
                device=self.device,
            ),
        )
        self.future = torch.as_tensor(cfg.future_steps, device=self.device)
        self.lookahead = int(self.future.max())
        self.act_dim = self.entity.num_actuators
        self.actions = action_map(body.model, self.entity.actuators, slice(None), cfg, cfg.body, self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(cfg.seed)
        self.segments = cfg.start_segments
        self.sampler = ClipSampler(
            self.ref.num_clips * self.segments, cfg.sampling, generator=self.generator, device=self.device
        )
        n, sites = self.num_envs, len(self.body.mimic_site_ids)
        self.clip = torch.zeros(n, dtype=torch.long, device=self.device)
        self.start = torch.zeros(n, dtype=torch.long, device=self.device)
        self.t = torch.zeros(n, dtype=torch.long, device=self.device)
        self.prev_action = torch.zeros(n, self.act_dim, device=self.device)
        self.prev_rel = torch.zeros(n, sites, 3, device=self.device)
        self.prev_root_vel = torch.zeros(n, 3, device=self.device)
        self.episode_return = torch.zeros(n, device=self.device)
        self.anchor = torch.zeros(n, 3, device=self.device)  # the reference's horizontal shift (follow_radius)
        self.obs_layout: ObsLayout | None = None  # set by the first observation
        self.obs_dim = self.reset()[self.agent].shape[1]
        self.obs_layouts = {self.agent: self.obs_layout}
        self.act_dims = {self.agent: self.act_dim}

    def _set_ground_variants(self) -> int:
        """Hand the simulator its ground variants as data (see `ground_variants`); return how many."""
        cfg = self.cfg
        if cfg.ground_variants == 1 and not cfg.friction_range:
            return 1
        floor = terrain_floor(cfg.terrain, cfg.terrain_height, cfg.terrain_seed, cfg.terrain_slope)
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

    # --- starts ---------------------------------------------------------------------------
    def _sample_starts(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(clip, start frame) for a new episode in every environment: a clip segment from the
        sampler, a uniform start in it (leaving room for the lookahead in a clip that ends)."""
        n = self.num_envs
        segment = self.sampler.sample(n)
        clip = segment // self.segments
        span = self._start_span(clip)
        u = (segment % self.segments + torch.rand(n, generator=self.generator, device=self.device)) / self.segments
        return clip, (u * span).long().clamp_max(span - 1)

    def _start_span(self, clip: torch.Tensor) -> torch.Tensor:
        """How many frames of each clip an episode may start on."""
        length = self.ref.lengths[clip]
        return torch.where(self.ref.cyclic_clips[clip], length, (length - 1 - self.lookahead - 10).clamp_min(1))

    def _start_segment(self, clip: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        """The sampler's index of the clip part an episode started in."""
        span = self._start_span(clip)
        within = (start * self.segments // span).clamp(0, self.segments - 1)
        return clip * self.segments + within

    # --- resets ---------------------------------------------------------------------------
    def _reset_where(
        self,
        mask: torch.Tensor,
        starts: torch.Tensor | None = None,
        full: bool = False,
        clips: torch.Tensor | None = None,
    ) -> None:
        """Start a new episode in the environments of `mask` (N,) at sampled reference states,
        or at frames `starts` of `clips` (the first clip by default); the other environments are
        left as they are. `full`: every environment starts (ground variant i % K for environment i)."""
        if starts is None:
            clip, start = self._sample_starts()
        else:
            clip, start = (torch.zeros_like(starts) if clips is None else clips), starts
        clip = torch.where(mask, clip, self.clip)
        start = torch.where(mask, start, self.start)
        # The start frame, and the one before it for the first step's site velocity: one lookup.
        both = self.ref.at(torch.stack([start, start - 1], dim=1), clip.unsqueeze(1), ("qpos", "rel_site_pos", "qvel"))
        frame = dataclasses.replace(both, qpos=both.qpos[:, 0], qvel=both.qvel[:, 0])
        if self.cfg.start_noise > 0:
            hinges = self.index.joint_q
            noise = torch.randn(self.num_envs, len(hinges), generator=self.generator, device=self.device)
            frame.qpos[:, hinges] += self.cfg.start_noise * noise
        if self.num_variants > 1:
            if full:
                variants = torch.arange(self.num_envs, device=self.device) % self.num_variants
            else:
                variants = torch.randint(
                    self.num_variants, (self.num_envs,), generator=self.generator, device=self.device
                )
            self.sim.assign_variants(mask, variants)
        self.sim.reset(mask, frame.qpos, frame.qvel, None)
        rows = mask.unsqueeze(1)
        self.clip, self.start = clip, start
        self.t = torch.where(mask, 0, self.t)
        self.prev_action = torch.where(rows, 0.0, self.prev_action)
        self.episode_return = torch.where(mask, 0.0, self.episode_return)
        self.anchor = torch.where(rows, 0.0, self.anchor)
        self.prev_rel = torch.where(rows.unsqueeze(2), both.rel_site_pos[:, 1], self.prev_rel)
        if self.free_root:
            self.prev_root_vel = torch.where(rows, frame.root_lin_vel, self.prev_root_vel)

    def reset(self, starts: torch.Tensor | None = None, clips: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Start every environment afresh: at sampled reference states, or with `starts` (one
        frame per environment, of the first clip or of `clips`) at those, e.g. to test every
        phase of a walk or every clip from its first frame."""
        starts, clips = checked_starts(starts, clips, self.ref.lengths, self.num_envs)
        everyone = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        self._reset_where(everyone, starts, full=True, clips=clips)
        return {self.agent: self._observe(self._context())}

    def steps_left_in_clip(self) -> torch.Tensor:
        """(N,) control steps each episode has before its clip's end truncates it (a cyclic clip:
        as many as an episode may last)."""
        left = self.ref.lengths[self.clip] - 1 - self.lookahead - self.start - self.t
        return torch.where(self.ref.cyclic_clips[self.clip], self.cfg.max_episode_steps - self.t, left)

    def reference_qpos(self) -> torch.Tensor:
        """(N, nq) the reference pose each environment tracks now (its clip, its frame)."""
        return self.ref.at(self.start + self.t, self.clip, ("qpos",)).qpos

    # --- the step context -----------------------------------------------------------------
    def _context(self, scored: ReferenceFrame | None = None) -> StepContext:
        s = self.sim.state().entity(self.entity)
        return StepContext(
            state=s,
            frame=self._sim_frame(s),
            body=self.index,
            frame_index=self.start + self.t,
            clip=self.clip,
            clip_lengths=self.ref.lengths,
            future_steps=self.future,
            prev_action=self.prev_action,
            prev_rel_sites=self.prev_rel,
            prev_root_vel=self.prev_root_vel,
            dt=self.dt,
            lookup=lambda frame, clip, fields, anchor=self.anchor: self._anchored(
                self.ref.at(frame, clip, fields), anchor
            ),
            scored=scored,
        )

    def _sim_frame(self, s: EntityState) -> Frame:
        return root_frame(s.root_quat if self.free_root else None, s.site_pos, self.forward_axis)

    def _observe(self, ctx: StepContext) -> torch.Tensor:
        """The recipe's observation terms, concatenated, with non-finite values zeroed: an
        unstable environment must not poison the batch."""
        parts = self.recipe.observe(ctx)
        if self.obs_layout is None:
            self.obs_layout = ObsLayout.of(parts)
        return torch.nan_to_num_(concat(parts), nan=0.0, posinf=0.0, neginf=0.0)

    # --- the reference's place (follow_radius) ---------------------------------------------
    def _anchored(self, ref: ReferenceFrame, anchor: torch.Tensor) -> ReferenceFrame:
        """The reference shifted by each environment's anchor (leading dims (N, ...))."""
        if not self.cfg.follow_radius or not self.free_root:
            return ref
        shift = anchor.view(self.num_envs, *([1] * (ref.root_site_pos.dim() - 2)), 3)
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
            pull = gap * (dist - radius).clamp_min(0.0) / dist.clamp_min(1e-9)
            self.anchor = self.anchor + torch.nn.functional.pad(pull, (0, 1))  # a new tensor: contexts keep theirs
        return self._anchored(ref, self.anchor)

    # --- step -----------------------------------------------------------------------------
    def step(self, actions: dict[str, torch.Tensor]) -> StepResult:
        ctrl = self.actions.controls_at(actions[self.agent], self.ref, self.start + self.t + 1, self.clip)
        unstable = self.sim.step(ctrl)
        self.t = self.t + 1
        s = self.sim.state().entity(self.entity)
        scored = self._follow(s, self.ref.at(self.start + self.t, self.clip, STEP_FIELDS))
        self.prev_action = ctrl
        ctx = self._context(scored)
        reward, terms = self.recipe.reward(ctx)
        terminated = self.recipe.terminated(ctx) | unstable
        reward = torch.where(unstable | ~torch.isfinite(reward), torch.zeros_like(reward), reward)
        clip_ends = ~self.ref.cyclic_clips[self.clip] & (self.steps_left_in_clip() <= 0)
        truncated = ~terminated & ((self.t >= self.cfg.max_episode_steps) | clip_ends)
        self.episode_return = self.episode_return + reward
        done = terminated | truncated
        metrics = {
            "joint_error_deg": torch.rad2deg(ctx.errors["qpos"].sqrt()),
            "joint_velocity_error_deg_s": torch.rad2deg(ctx.errors["qvel"].sqrt()),
            "site_error_cm": 100 * ctx.site_deviation,
            "root_error_cm": 100 * ctx.root_deviation,
        }
        if s.act.shape[1]:  # a PD body has targets, not activations, to average
            metrics["muscle_activation"] = s.act.mean(dim=1)
        episodes = Episodes(done, self.episode_return, self.t, truncated)  # never written in place
        if self.sampler.choices > 1:  # one clip in one segment: nothing to choose between
            self.sampler.update(self._start_segment(self.clip, self.start), terminated, done)
        self.prev_rel = ctx.frame.rel_sites
        if self.free_root:
            self.prev_root_vel = s.root_lin_vel
        self._reset_where(done)
        return StepResult(
            obs={self.agent: self._observe(self._context())},
            reward={self.agent: reward},
            terminated=terminated,
            truncated=truncated,
            final_obs=LazyObs({self.agent: lambda: self._observe(ctx)}),
            episodes=episodes,
            terms={k: v.mean() for k, v in terms.items()},
            metrics=metrics,
            unstable=unstable.sum(),
        )
