"""A task's observations, rewards and terminations as named terms: small pure functions of a
read-only `StepContext`, listed in a `Recipe` (mjlab's term configs, rsl_rl's batched tensors).

    obs   = [term(ctx) for term in recipe.observations]          # named: ObsLayout
    total = prod(factors) * sum(weight * term(ctx) for rewards)   # each term logged by name
    done  = any(term(ctx) for term in recipe.terminations)

A term's `params` are its settings (scales, indices, thresholds), bound when the recipe is built
for a body; an observation term also names how its columns mirror left to right
(`tasks/symmetry.py`), so the symmetry loss's map is built from the same list the observation is.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import torch

from biomimic.sim.base import EntityState
from biomimic.tasks.geometry import heading_rotation, quat_to_mat, rotation_angle, to_frame
from biomimic.tasks.reference import ReferenceFrame

# What each reference lookup reads (`ReferenceTrajectory.at`): the frame a step is scored on,
# and the frames ahead the policy sees.
STEP_FIELDS = ("qpos", "rel_site_pos", "root_site_pos", "qvel", "rel_site_vel", "site_mat")
FUTURE_FIELDS = ("qpos", "rel_site_pos", "root_site_pos")


class Frame(NamedTuple):
    root: torch.Tensor  # (N, 3)
    root_mat: torch.Tensor  # (N, 3, 3) root orientation
    heading: torch.Tensor  # (N, 3, 3) world-to-heading (yaw only)
    rel_sites: torch.Tensor  # (N, S, 3) sites relative to the root, in the heading frame


def root_frame(root_quat: torch.Tensor | None, site_pos: torch.Tensor, forward_axis: torch.Tensor) -> Frame:
    """Root position (its tracked site, the first) and orientation, world-to-heading rotation and
    site positions relative to the root in that heading frame, for a batch of poses (simulated
    or reference); `root_quat` is None for a body fixed to the world."""
    n, device = site_pos.shape[0], site_pos.device
    if root_quat is None:
        eye = torch.eye(3, device=device).expand(n, 3, 3)
        return Frame(torch.zeros(n, 3, device=device), eye, eye, site_pos)
    root, root_mat = site_pos[:, 0], quat_to_mat(root_quat)
    heading = heading_rotation(root_mat, forward_axis)
    return Frame(root, root_mat, heading, to_frame(heading, site_pos - root.unsqueeze(1)))


class lazy:  # noqa: N801 (a decorator, named like `property`)
    """`functools.cached_property` without its lock (Python 3.11's takes an RLock on every first
    read, which costs time in the step and stops `torch.compile` from tracing through)."""

    def __init__(self, fn):
        self.fn, self.name, self.__doc__ = fn, fn.__name__, fn.__doc__

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        value = obj.__dict__[self.name] = self.fn(obj)  # the instance's own entry shadows this descriptor
        return value


@dataclass(frozen=True)
class BodyIndex:
    """The agent's body, as the terms address it (tensors on the task's device)."""

    joint_q: torch.Tensor  # qpos columns of its independent hinges and slides
    joint_v: torch.Tensor  # their qvel columns
    free_root: bool


@dataclass(frozen=True, eq=False)
class StepContext:
    """What the terms read for one agent at one step, batched over environments. Derived values
    (the reference at this step, the frames ahead, the tracking errors) are computed on first
    use and shared by every term that reads them; nothing here is written by a term."""

    state: EntityState
    frame: Frame  # the simulated body's root frame
    body: BodyIndex
    frame_index: torch.Tensor  # (N,) the reference frame this step is scored on
    clip: torch.Tensor  # (N,) the clip each environment tracks
    clip_lengths: torch.Tensor  # (clips,) each clip's length in control steps
    future_steps: torch.Tensor  # (K,) frames ahead the policy sees
    prev_action: torch.Tensor  # (N, act) the action of the step before
    prev_rel_sites: torch.Tensor  # (N, S, 3) `frame.rel_sites` a step before
    prev_root_vel: torch.Tensor  # (N, 3) the root's world linear velocity a step before
    dt: float
    lookup: Callable[[torch.Tensor, torch.Tensor, tuple[str, ...]], ReferenceFrame]
    """Reference values at (frame, clip), where the reference now is (`follow_radius`)."""
    scored: ReferenceFrame | None = None  # the step's reference when the step already read it

    @lazy
    def ref(self) -> ReferenceFrame:
        """The reference at this step (STEP_FIELDS)."""
        if self.scored is not None:
            return self.scored
        return self.lookup(self.frame_index, self.clip, STEP_FIELDS)

    @lazy
    def future(self) -> ReferenceFrame:
        """(N, K) the reference frames ahead (FUTURE_FIELDS)."""
        frames = self.frame_index.unsqueeze(1) + self.future_steps.unsqueeze(0)
        return self.lookup(frames, self.clip.unsqueeze(1), FUTURE_FIELDS)

    @lazy
    def phase(self) -> torch.Tensor:
        """(N,) where in its clip's cycle the reference is, in radians."""
        length = self.clip_lengths[self.clip]
        local = torch.remainder(self.frame_index, length).float()
        return 2 * torch.pi * local / length.float()

    @lazy
    def rel_site_vel(self) -> torch.Tensor:
        """(N, S, 3) velocity of the sites relative to the root (heading frame), by difference."""
        return (self.frame.rel_sites - self.prev_rel_sites) / self.dt

    @lazy
    def errors(self) -> dict[str, torch.Tensor]:
        """(N,) squared tracking errors, means over joints or sites (so scales transfer between
        bodies): the tracking reward's inputs and the logged tracking figures."""
        s, ref, q, v = self.state, self.ref, self.body.joint_q, self.body.joint_v
        zero = torch.zeros(s.qpos.shape[0], device=s.qpos.device)
        root = self.body.free_root
        return {
            "qpos": mean_sq(s.qpos[:, q], ref.qpos[:, q]),
            "qvel": mean_sq(s.qvel[:, v], ref.qvel[:, v]),
            "root_pos": (s.root_pos - ref.root_pos).square().sum(1) if root else zero,
            "root_vel": (s.root_lin_vel - ref.root_lin_vel).square().sum(1) if root else zero,
            "site_pos": mean_sq_norm(self.frame.rel_sites, ref.rel_site_pos),
            "site_ori": rotation_angle(s.site_mat, ref.site_mat).square().mean(1),
            "site_vel": mean_sq_norm(self.rel_site_vel, ref.rel_site_vel),
        }

    @lazy
    def site_deviation(self) -> torch.Tensor:
        """(N,) mean distance of the sites from the reference's, relative to the root (m)."""
        return (self.frame.rel_sites - self.ref.rel_site_pos).norm(dim=-1).mean(1)

    @lazy
    def root_deviation(self) -> torch.Tensor:
        """(N,) distance of the root's site from the reference's (m); 0 for a fixed body."""
        if not self.body.free_root:
            return torch.zeros_like(self.site_deviation)
        return (self.state.site_pos[:, 0] - self.ref.root_site_pos).norm(dim=-1)


def mean_sq(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Mean squared difference over all but the first (batch) dimension."""
    return (a - b).square().flatten(1).mean(dim=1)


def mean_sq_norm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Mean over items of the squared vector-norm difference, for (N, items, 3) tensors."""
    return (a - b).square().sum(dim=-1).flatten(1).mean(dim=1)


@dataclass(frozen=True)
class ObsTerm:
    name: str
    fn: Callable[..., torch.Tensor]  # (ctx, **params) -> (N, size)
    mirror: str | None = None
    """How its columns map under a left-right reflection (a kind `tasks/symmetry.py` knows);
    None: no mirror map (the symmetry loss then refuses the task)."""
    params: Mapping = field(default_factory=dict)

    def __call__(self, ctx: StepContext) -> torch.Tensor:
        return self.fn(ctx, **self.params)


@dataclass(frozen=True)
class RewardTerm:
    name: str
    fn: Callable[..., torch.Tensor]  # (ctx, **params) -> (N,)
    weight: float
    params: Mapping = field(default_factory=dict)

    def __call__(self, ctx: StepContext) -> torch.Tensor:
        return self.fn(ctx, **self.params)


@dataclass(frozen=True)
class RewardFactor:
    """Multiplies the whole reward by `factor` where its condition holds (logged as the share of
    environments it held in)."""

    name: str
    fn: Callable[..., torch.Tensor]  # (ctx, **params) -> (N,) bool
    factor: float
    params: Mapping = field(default_factory=dict)

    def __call__(self, ctx: StepContext) -> torch.Tensor:
        return self.fn(ctx, **self.params)


@dataclass(frozen=True)
class DoneTerm:
    """An early end of the episode (a failure, not a time out)."""

    name: str
    fn: Callable[..., torch.Tensor]  # (ctx, **params) -> (N,) bool
    params: Mapping = field(default_factory=dict)

    def __call__(self, ctx: StepContext) -> torch.Tensor:
        return self.fn(ctx, **self.params)


@dataclass(frozen=True)
class Recipe:
    """A task's terms, in order."""

    observations: tuple[ObsTerm, ...]
    rewards: tuple[RewardTerm, ...]
    terminations: tuple[DoneTerm, ...]
    factors: tuple[RewardFactor, ...] = ()

    def observe(self, ctx: StepContext) -> list[tuple[str, torch.Tensor]]:
        return [(term.name, term(ctx)) for term in self.observations]

    def reward(self, ctx: StepContext) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The total reward and each term's value (a factor's: where it held)."""
        values = {term.name: term(ctx) for term in self.rewards}
        total = sum(term.weight * values[term.name] for term in self.rewards)
        for factor in self.factors:
            held = factor(ctx)
            total = total * torch.where(held, factor.factor, 1.0)
            values[factor.name] = held.float()
        return total, values

    def terminated(self, ctx: StepContext) -> torch.Tensor:
        ends = [term(ctx) for term in self.terminations]
        if not ends:
            return torch.zeros(ctx.state.qpos.shape[0], dtype=torch.bool, device=ctx.state.qpos.device)
        return functools.reduce(torch.logical_or, ends)

    @property
    def mirror_kinds(self) -> dict[str, str | None]:
        return {term.name: term.mirror for term in self.observations}
