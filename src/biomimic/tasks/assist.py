"""The assistive pair as a batched two-agent task (`tasks/interface.py`): a supporter and an
impaired recipient in one world per environment, each tracking its own role of a `PairMotion`
with the seat of the clip, through real contact. AssistMimic's parts (`../shared/reference.md`
section 2): per-agent observations with the partner and the contacts (`tasks/recipes/assist.py`),
shared episode ends, the recipient's impairment as per-environment dynamics scales, reward
sharing, dynamic retargeting of the supporter's hands, physical state initialization.

    obs = task.reset()                                  # {"supporter": (N, obs), "recipient": ...}
    result = task.step({"supporter": a_s, "recipient": a_r})
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from biomimic.bodies import Body, load_body
from biomimic.bodies.entity import EntityIndex
from biomimic.bodies.scene import Scene, build_scene
from biomimic.errors import ConfigError
from biomimic.motion.help_up import help_up_pair
from biomimic.motion.pair import PairMotion
from biomimic.motion.seat import Seat
from biomimic.sim import Simulator
from biomimic.sim.base import EntityState
from biomimic.sim.factory import make_simulator
from biomimic.tasks.actions import ActionMap, action_map
from biomimic.tasks.geometry import heading_rotation, quat_to_mat
from biomimic.tasks.impairment import Impairment, impairment_scales
from biomimic.tasks.interface import Episodes, LazyObs, StepResult
from biomimic.tasks.observations import ObsLayout, concat
from biomimic.tasks.recipes import RecipeSetup, build_recipe
from biomimic.tasks.recipes.assist import CONTACT_SENSORS, MOVED_SITES, ROLES, AssistConfig, PairContext
from biomimic.tasks.reference import ReferenceFrame, ReferenceTrajectory
from biomimic.tasks.sampling import ClipSampler, checked_starts
from biomimic.tasks.terms import BodyIndex, Recipe, root_frame

PASSIVE = 1e-6  # the factor on a passive person's gains and torque caps (scales must be positive)


def _columns(addresses, device) -> torch.Tensor:
    """Addresses (a slice or an array) as an index tensor."""
    return torch.as_tensor(np.r_[addresses] if isinstance(addresses, slice) else addresses, device=device)


def load_pairs(source: str) -> list[PairMotion]:
    """'help_up' (the generated pair), a pair `.npz`, or a folder of them (one clip each)."""
    if source == "help_up":
        return [help_up_pair()[0]]
    path = Path(source)
    files = sorted(path.glob("*.npz")) if path.is_dir() else [path]
    if not files:
        raise ConfigError(f"{path}: no pair motions (.npz) in this folder")
    return [PairMotion.load(f) for f in files]


def pair_scene(pairs: list[PairMotion]) -> Scene:
    """Both people on their own sized humanoids in one world, with the clips' seat."""
    bodies = {role: pairs[0].motions[role].body for role in ROLES}
    seats = {str(p.metadata.get("seat")) for p in pairs}
    for p in pairs:
        if sorted(p.roles) != sorted(ROLES):
            raise ConfigError(f"a pair task needs roles {list(ROLES)}, a clip has {p.roles}")
        other = {role: p.motions[role].body for role in ROLES}
        if other != bodies:
            raise ConfigError(f"every clip of a pair task needs the same two bodies: {bodies} vs {other}")
    if len(seats) != 1:
        raise ConfigError(f"every clip of a pair task needs the same seat (one scene), got {sorted(seats)}")
    boxes = {"seat": Seat.of(pairs[0]).box()} if "seat" in pairs[0].metadata else {}
    return build_scene(bodies, boxes=boxes)


@dataclass
class _Role:
    """One agent: its entity in the scene, its body and reference, its recipe and step memory."""

    name: str
    entity: EntityIndex
    body: Body
    forward_axis: torch.Tensor
    ref: ReferenceTrajectory
    index: BodyIndex
    recipe: Recipe
    actions: ActionMap
    qpos: torch.Tensor  # its scene qpos columns
    qvel: torch.Tensor
    actuators: torch.Tensor  # its scene actuator ids
    touch: torch.Tensor  # sensordata columns of CONTACT_SENSORS
    force_caps: torch.Tensor  # (N, act) its torque caps after impairment
    prev_action: torch.Tensor
    prev_rel: torch.Tensor
    prev_root_vel: torch.Tensor
    layout: ObsLayout | None = None


class AssistTask:
    def __init__(self, cfg: AssistConfig, scene: Scene, pairs: list[PairMotion], sim: Simulator):
        self.cfg, self.scene, self.sim = cfg, scene, sim
        self.num_envs, self.device, self.dt = sim.num_envs, sim.device, sim.control_dt
        self.agents = ROLES
        self.agent = ROLES[0]  # whose return `Episodes` reports
        self.clip_names = [p.metadata.get("name") or f"pair{i}" for i, p in enumerate(pairs)]
        self.future = torch.as_tensor(cfg.future_steps, device=self.device)
        self.lookahead = int(self.future.max())
        n, dev = self.num_envs, self.device
        self.roles = {name: self._role(name, [p.motions[name] for p in pairs]) for name in ROLES}
        self.forward_axis = self.roles["supporter"].forward_axis  # the humanoid's, the same for both
        site_names = [s for s, _ in self.roles["supporter"].body.info.mimic_sites]
        self.moved_sites = torch.as_tensor([site_names.index(s) for s in MOVED_SITES], device=dev)
        self.ankles = torch.as_tensor([site_names.index(f"mimic_ankle_{side}") for side in "lr"], device=dev)
        self.qpos0 = torch.as_tensor(scene.model.qpos0, dtype=torch.float32, device=dev)
        self.model = scene.model  # the compiled world, as a viewer draws it
        self.root_qpos = [int(r.qpos[r.entity.root_q]) for r in self.roles.values()]  # each free root's x column
        self.generator = torch.Generator(device=dev).manual_seed(cfg.seed)
        first = self.roles["supporter"].ref
        self.num_clips, self.lengths = first.num_clips, first.lengths
        self.sampler = ClipSampler(self.num_clips, cfg.sampling, generator=self.generator, device=dev)
        self.clip = torch.zeros(n, dtype=torch.long, device=dev)
        self.start = torch.zeros(n, dtype=torch.long, device=dev)
        self.t = torch.zeros(n, dtype=torch.long, device=dev)
        self.episode_return = torch.zeros(n, device=dev)
        self._psi_init()
        self.set_impairments([cfg.impairment] * n)
        obs = self.reset()
        self.obs_layouts = {r: self.roles[r].layout for r in ROLES}
        self.act_dims = {r: self.roles[r].entity.num_actuators for r in ROLES}
        self.obs_dim = {r: o.shape[1] for r, o in obs.items()}

    def _role(self, name: str, motions: list) -> _Role:
        n, dev, model = self.num_envs, self.device, self.scene.model
        entity = self.scene.entities[name]
        body = load_body(motions[0].body)
        fwd = torch.as_tensor(body.info.forward_axis, dtype=torch.float32, device=dev)
        relative = lambda q, p: root_frame(q, p, fwd).rel_sites  # noqa: E731
        ref = ReferenceTrajectory(motions, body.model, body.mimic_site_ids, self.dt, dev, relative)
        sites = [s for s, _ in body.info.mimic_sites]
        setup = RecipeSetup(name, entity, True, sites, len(entity.foot_sensor_adr), ref, dev, role=name)
        touch = [model.sensor_adr[model.sensor(entity.prefix + s).id] for s in CONTACT_SENSORS]
        act = entity.num_actuators
        return _Role(
            name=name,
            entity=entity,
            body=body,
            forward_axis=fwd,
            ref=ref,
            index=BodyIndex(_columns(entity.joint_q, dev), _columns(entity.joint_v, dev), free_root=True),
            recipe=build_recipe(self.cfg, setup),
            actions=action_map(model, entity.actuators, entity.qpos, self.cfg, name, dev),
            qpos=_columns(entity.qpos, dev),
            qvel=_columns(entity.qvel, dev),
            actuators=_columns(entity.actuators, dev),
            touch=_columns(touch, dev),
            force_caps=torch.zeros(n, act, device=dev),  # set with the impairment
            prev_action=torch.zeros(n, act, device=dev),
            prev_rel=torch.zeros(n, len(sites), 3, device=dev),
            prev_root_vel=torch.zeros(n, 3, device=dev),
        )

    # --- impairment ----------------------------------------------------------------------
    def set_impairments(self, per_env: Sequence[Impairment]) -> None:
        """The recipient's impairment in each environment (mass, gains, torque caps), handed to
        the simulator as dynamics scales; the recipient's torque caps follow for its terms."""
        if len(per_env) != self.num_envs:
            raise ConfigError(f"one impairment per environment: {self.num_envs}, got {len(per_env)}")
        rec, model = self.roles["recipient"], self.scene.model
        scales = impairment_scales(model, rec.entity, per_env)
        for name, role in self.roles.items():
            if getattr(self.cfg, f"{name}_mode") == "passive":  # a baseline: the person gives no torque
                columns = role.actuators.cpu().numpy()
                scales.gain[:, columns] = scales.force[:, columns] = PASSIVE
        self.sim.set_dynamics_scales(scales)
        columns = rec.actuators.cpu().numpy()
        caps = self.scene.model.actuator_forcerange[columns, 1] * scales.force[:, columns]
        rec.force_caps = torch.as_tensor(caps, dtype=torch.float32, device=self.device)

    # --- starts and resets ---------------------------------------------------------------
    def _psi_init(self) -> None:
        """Physical state initialization's buffer of recent good simulated states (and the frame
        of the clip each was at); the row past the end takes the writes of rows not kept."""
        b, m, dev = self.cfg.psi_buffer, self.scene.model, self.device
        self.psi_qpos = torch.zeros(b + 1, m.nq, device=dev)
        self.psi_qvel = torch.zeros(b + 1, m.nv, device=dev)
        self.psi_clip = torch.zeros(b + 1, dtype=torch.long, device=dev)
        self.psi_frame = torch.zeros(b + 1, dtype=torch.long, device=dev)
        self.psi_filled = torch.zeros(b + 1, dtype=torch.bool, device=dev)

    def _psi_keep(self, good: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        b = self.cfg.psi_buffer
        slot = torch.randint(b, (self.num_envs,), generator=self.generator, device=self.device)
        slot = torch.where(good, slot, b)
        self.psi_qpos.index_copy_(0, slot, qpos)
        self.psi_qvel.index_copy_(0, slot, qvel)
        self.psi_clip.index_copy_(0, slot, self.clip)
        self.psi_frame.index_copy_(0, slot, self.start + self.t)
        self.psi_filled.index_fill_(0, slot, True)

    def _start_span(self, clip: torch.Tensor) -> torch.Tensor:
        return (self.lengths[clip] - 1 - self.lookahead - 10).clamp_min(1)

    def _reset_where(
        self, mask: torch.Tensor, starts: torch.Tensor | None = None, clips: torch.Tensor | None = None
    ) -> None:
        n, dev = self.num_envs, self.device
        if starts is None:
            clip = self.sampler.sample(n)
            u = torch.rand(n, generator=self.generator, device=dev)
            start = (u * self._start_span(clip)).long()
        else:
            clip, start = (torch.zeros_like(starts) if clips is None else clips), starts
        qpos = self.qpos0.expand(n, -1).clone()
        qvel = torch.zeros(n, self.scene.model.nv, device=dev)
        refs = {}
        for role in self.roles.values():
            frames = torch.stack([start, start - 1], dim=1)  # and the one before, for the first site velocity
            both = role.ref.at(frames, clip.unsqueeze(1), ("qpos", "rel_site_pos", "qvel"))
            refs[role.name] = both
            qpos[:, role.qpos], qvel[:, role.qvel] = both.qpos[:, 0], both.qvel[:, 0]
        if self.cfg.start_noise > 0:
            for role in self.roles.values():
                hinges = role.qpos[role.index.joint_q]
                noise = torch.randn(n, len(hinges), generator=self.generator, device=dev) * self.cfg.start_noise
                qpos[:, hinges] += noise
        psi = torch.zeros(n, dtype=torch.bool, device=dev)
        if self.cfg.psi_share > 0 and starts is None:
            pick = torch.randint(self.cfg.psi_buffer, (n,), generator=self.generator, device=dev)
            draw = torch.rand(n, generator=self.generator, device=dev) < self.cfg.psi_share
            psi = draw & self.psi_filled[pick]
            qpos = torch.where(psi.unsqueeze(1), self.psi_qpos[pick], qpos)
            qvel = torch.where(psi.unsqueeze(1), self.psi_qvel[pick], qvel)
            clip = torch.where(psi, self.psi_clip[pick], clip)
            start = torch.where(psi, self.psi_frame[pick], start)
        self.sim.reset(mask, qpos, qvel, None)
        self.clip, self.start = torch.where(mask, clip, self.clip), torch.where(mask, start, self.start)
        self.t = torch.where(mask, 0, self.t)
        self.episode_return = torch.where(mask, 0.0, self.episode_return)
        rows = mask.unsqueeze(1)
        s = self.sim.state()
        for role in self.roles.values():
            both = refs[role.name]
            # A start from a simulated state has no reference-frame predecessor: its own sites.
            prev = torch.where(psi.view(n, 1, 1), self._frame(s.entity(role.entity)).rel_sites, both.rel_site_pos[:, 1])
            role.prev_action = torch.where(rows, 0.0, role.prev_action)
            role.prev_rel = torch.where(rows.unsqueeze(2), prev, role.prev_rel)
            root_vel = qvel[:, role.qvel][:, role.entity.root_v : role.entity.root_v + 3]
            role.prev_root_vel = torch.where(rows, root_vel, role.prev_root_vel)

    def reset(self, starts: torch.Tensor | None = None, clips: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Every environment afresh: sampled starts (and physical states), or frames `starts`
        of the first clip or of `clips` (one pair clip per environment)."""
        starts, clips = checked_starts(starts, clips, self.lengths, self.num_envs)
        self._reset_where(torch.ones(self.num_envs, dtype=torch.bool, device=self.device), starts, clips)
        return self._observe(self._contexts())

    def reference_qpos(self) -> torch.Tensor:
        """(N, nq) the scene pose of both references now (the seat and floor as built)."""
        qpos = self.qpos0.expand(self.num_envs, -1).clone()
        for role in self.roles.values():
            qpos[:, role.qpos] = role.ref.at(self.start + self.t, self.clip, ("qpos",)).qpos
        return qpos

    # --- dynamic retargeting -------------------------------------------------------------
    def hand_shift(self, states: dict[str, EntityState]) -> torch.Tensor:
        """(N, len(MOVED_SITES), 3) where the supporter's hand references move to (world): by the
        recipient's tracking error at the recipient site nearest each hand in the reference,
        while the two roots are within `retarget_gate` of each other; zero elsewhere."""
        sup, rec = self.roles["supporter"], self.roles["recipient"]
        frame = self.start + self.t
        ref_s = sup.ref.at(frame, self.clip, ("site_pos",)).site_pos[:, self.moved_sites]  # (N, H, 3)
        ref_r = rec.ref.at(frame, self.clip, ("site_pos",)).site_pos  # (N, S, 3)
        nearest = (ref_s.unsqueeze(2) - ref_r.unsqueeze(1)).norm(dim=-1).argmin(dim=2)  # (N, H)
        error = states["recipient"].site_pos - ref_r
        shift = torch.gather(error, 1, nearest.unsqueeze(-1).expand(-1, -1, 3))
        gap = (states["supporter"].root_pos[:, :2] - states["recipient"].root_pos[:, :2]).norm(dim=-1)
        return shift * (gap < self.cfg.retarget_gate).view(-1, 1, 1)

    def _moved(self, ref: ReferenceFrame, shift: torch.Tensor) -> ReferenceFrame:
        """The supporter's reference with its hand sites moved by `shift` (leading dims (N, ...))."""
        n, h = shift.shape[:2]
        extra = [1] * (ref.qpos.dim() - 2)
        world = shift.view(n, *extra, h, 3)
        moved = {}
        if ref.rel_site_pos is not None:
            heading = heading_rotation(quat_to_mat(ref.root_quat), self.forward_axis)  # (..., 3, 3)
            rel = ref.rel_site_pos.clone()
            rel[..., self.moved_sites, :] += (heading.unsqueeze(-3) @ world.unsqueeze(-1)).squeeze(-1)
            moved["rel_site_pos"] = rel
        if ref.site_pos is not None:
            pos = ref.site_pos.clone()
            pos[..., self.moved_sites, :] += world
            moved["site_pos"] = pos
        return dataclasses.replace(ref, **moved)

    # --- contexts ------------------------------------------------------------------------
    def _frame(self, s: EntityState):
        return root_frame(s.root_quat, s.site_pos, self.forward_axis)

    def _contexts(self) -> dict[str, PairContext]:
        state = self.sim.state()
        states = {r: state.entity(self.roles[r].entity) for r in ROLES}
        frames = {r: self._frame(s) for r, s in states.items()}
        shift = self.hand_shift(states) if self.cfg.retarget_gate > 0 else None
        out = {}
        for k, name in enumerate(ROLES):
            role, partner = self.roles[name], ROLES[1 - k]
            if name == "supporter" and shift is not None:
                lookup = lambda f, c, fields, ref=role.ref: self._moved(ref.at(f, c, fields), shift)  # noqa: E731
            else:
                lookup = role.ref.at
            out[name] = PairContext(
                state=states[name], frame=frames[name], body=role.index, frame_index=self.start + self.t,
                clip=self.clip, clip_lengths=self.lengths, future_steps=self.future, prev_action=role.prev_action,
                prev_rel_sites=role.prev_rel, prev_root_vel=role.prev_root_vel, dt=self.dt, lookup=lookup,
                partner=states[partner],
                partner_frame=frames[partner], touch=state.sensordata[:, role.touch], force_caps=role.force_caps,
                role=k,
            )  # fmt: skip
        return out

    def _observe(self, contexts: dict[str, PairContext]) -> dict[str, torch.Tensor]:
        out = {}
        for name, ctx in contexts.items():
            role = self.roles[name]
            parts = role.recipe.observe(ctx)
            if role.layout is None:
                role.layout = ObsLayout.of(parts)
            out[name] = torch.nan_to_num_(concat(parts), nan=0.0, posinf=0.0, neginf=0.0)
        return out

    def _replay(self) -> None:
        """Put the roles in 'replay' mode onto their reference (a kinematic baseline), keeping the
        others' simulated states."""
        replayed = [r for name, r in self.roles.items() if getattr(self.cfg, f"{name}_mode") == "replay"]
        if not replayed:
            return
        s = self.sim.state()
        qpos, qvel = s.qpos.clone(), s.qvel.clone()
        for role in replayed:
            ref = role.ref.at(self.start + self.t, self.clip, ("qpos", "qvel"))
            qpos[:, role.qpos], qvel[:, role.qvel] = ref.qpos, ref.qvel
        self.sim.reset(torch.ones(self.num_envs, dtype=torch.bool, device=self.device), qpos, qvel, None)

    # --- step ----------------------------------------------------------------------------
    def step(self, actions: dict[str, torch.Tensor]) -> StepResult:
        ctrl = torch.zeros(self.num_envs, self.scene.model.nu, device=self.device)
        reached = self.start + self.t + 1
        for name, role in self.roles.items():
            ctrl[:, role.actuators] = role.actions.controls_at(actions[name], role.ref, reached, self.clip)
        unstable = self.sim.step(ctrl)
        self.t = self.t + 1
        self._replay()
        for role in self.roles.values():
            role.prev_action = ctrl[:, role.actuators]
        frame = self.start + self.t
        ctx = self._contexts()
        rewards, terms, terminated, deviated = {}, {}, unstable.clone(), {}
        for name, c in ctx.items():
            rewards[name], own = self.roles[name].recipe.reward(c)
            terms.update({f"{name}/{k}": v.mean() for k, v in own.items()})
            deviated[name] = torch.zeros_like(unstable)
            if getattr(self.cfg, f"{name}_mode") == "policy":  # a baseline's passive or replayed person tracks nothing
                deviated[name] = self.roles[name].recipe.terminated(c)
                terminated = terminated | deviated[name]
        share = self.cfg.reward_share
        rewards["supporter"] = (1 - share) * rewards["supporter"] + share * rewards["recipient"]
        for name in ROLES:
            r = rewards[name]
            rewards[name] = torch.where(unstable | ~torch.isfinite(r), torch.zeros_like(r), r)
        clip_ends = frame + self.lookahead >= self.lengths[self.clip] - 1
        truncated = ~terminated & ((self.t >= self.cfg.max_episode_steps) | clip_ends)
        done = terminated | truncated
        self.episode_return = self.episode_return + rewards[self.agent]
        deviation = {name: c.site_deviation for name, c in ctx.items()}
        rec = ctx["recipient"].state
        balance = rec.com[:, :2] - rec.site_pos[:, self.ankles, :2].mean(dim=1)  # from between its ankles
        metrics = {
            "mpjpe_mm": 500.0 * (deviation["supporter"] + deviation["recipient"]),
            **{f"{name}_site_error_cm": 100 * d for name, d in deviation.items()},
            **{f"{name}_root_error_cm": 100 * c.root_deviation for name, c in ctx.items()},
            "recipient_root_height": rec.root_height,
            "recipient_com_offset_cm": 100 * balance.norm(dim=1),
            "recipient_peak_torque": rec.muscle_force.abs().amax(dim=1),
            **{f"{name}_deviated": d.float() for name, d in deviated.items()},  # who ended the episode
        }
        episodes = Episodes(done, self.episode_return, self.t, truncated)
        if self.num_clips > 1:
            self.sampler.update(self.clip, terminated, done)
        if self.cfg.psi_share > 0:
            limit = 0.5 * self.cfg.site_deviation_threshold
            s = self.sim.state()
            self._psi_keep(~done & (deviation["supporter"] < limit) & (deviation["recipient"] < limit), s.qpos, s.qvel)
        for name, role in self.roles.items():
            role.prev_rel = ctx[name].frame.rel_sites
            role.prev_root_vel = ctx[name].state.root_lin_vel
        self._reset_where(done)
        return StepResult(
            obs=self._observe(self._contexts()),
            reward=rewards,
            terminated=terminated,
            truncated=truncated,
            final_obs=LazyObs({name: (lambda c=c, k=name: self._observe({k: c})[k]) for name, c in ctx.items()}),
            episodes=episodes,
            terms=terms,
            metrics=metrics,
            unstable=unstable.sum(),
        )


def make_assist_task(cfg: AssistConfig) -> AssistTask:
    cfg.check()
    pairs = load_pairs(cfg.motion)
    scene = pair_scene(pairs)
    sim = make_simulator(
        cfg.backend, scene.model, cfg.num_envs, scene.control_substeps, scene.site_ids, scene.foot_sensor_adr,
        nthread=cfg.nthread, device=cfg.device, solver=cfg.solver,
    )  # fmt: skip
    return AssistTask(cfg, scene, pairs, sim)
