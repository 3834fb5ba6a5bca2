"""The contract between a task and whatever drives it (a learner, an evaluation, a viewer).

rsl_rl's `VecEnv`, typed, with agents: a task has one or more named agents (a single body is
one; an assistive pair is a supporter and a recipient), each with its own observation layout,
action size, observations and rewards; episodes, and so `terminated` / `truncated`, are shared.
Everything is a batched tensor on the task's device, one row per environment, and nothing in
a step is read back to the host.

    obs = task.reset()                        # {agent: (N, obs)}
    result = task.step({agent: actions})      # StepResult
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import torch

from biomimic.tasks.observations import ObsLayout


@dataclass
class Episodes:
    """The episodes that ended in a step: rows of the batch where `done` holds (a mask, so the
    step's tensors keep their shapes; read the other fields through it)."""

    FIELDS: ClassVar[tuple[str, ...]] = ("returns", "lengths", "success")

    done: torch.Tensor  # (N,) bool: an episode ended in this environment
    returns: torch.Tensor  # (N,) its summed reward (of the task's first agent)
    lengths: torch.Tensor  # (N,) its control steps
    success: torch.Tensor  # (N,) bool: ended by time or the clip's end, not by a failure

    def ended(self) -> dict[str, torch.Tensor]:
        """The fields of the ended episodes only (reads the mask back: for logs and tests)."""
        return {k: getattr(self, k)[self.done] for k in self.FIELDS}


@dataclass
class StepResult:
    obs: dict[str, torch.Tensor]  # after automatic resets
    reward: dict[str, torch.Tensor]  # (N,) per agent
    terminated: torch.Tensor  # (N,) bool: failed (or unstable); shared by every agent
    truncated: torch.Tensor  # (N,) bool: out of time or clip, not failed
    # Observations before the resets, to bootstrap truncated episodes from; None when no episode
    # was truncated (the common step: the task then observes once).
    final_obs: dict[str, torch.Tensor] | None
    episodes: Episodes
    terms: dict[str, torch.Tensor]  # each reward term's mean over environments (0-d tensors)
    metrics: dict[str, torch.Tensor]  # (N,) tracking figures of this step
    unstable: torch.Tensor  # 0-d: environments whose simulation went unstable and were reset


class VecTask(Protocol):
    agents: tuple[str, ...]
    num_envs: int
    device: torch.device
    dt: float
    obs_layouts: dict[str, ObsLayout]
    act_dims: dict[str, int]

    def reset(self) -> dict[str, torch.Tensor]: ...

    def step(self, actions: dict[str, torch.Tensor]) -> StepResult: ...
