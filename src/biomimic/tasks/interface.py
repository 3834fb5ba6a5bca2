"""The contract between a task and whatever drives it (a learner, an evaluation, a viewer).

rsl_rl's `VecEnv`, typed, with agents: a task has one or more named agents (a single body is
one; an assistive pair is a supporter and a recipient), each with its own observation layout,
action size, observations and rewards; episodes, and so `terminated` / `truncated`, are shared.
Everything is a batched tensor on the task's device, one row per environment, and nothing in
a step is read back to the host by the task (a CPU physics backend reads its controls and reset
mask, as it must).

    obs = task.reset()                        # {agent: (N, obs)}
    result = task.step({agent: actions})      # StepResult
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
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


class LazyObs(Mapping):
    """Per-agent observations computed on first read from a step's (immutable) context."""

    def __init__(self, observe: dict[str, Callable[[], torch.Tensor]]):
        self._observe, self._done = observe, {}

    def __getitem__(self, agent: str) -> torch.Tensor:
        if agent not in self._done:
            self._done[agent] = self._observe[agent]()
        return self._done[agent]

    def __iter__(self):
        return iter(self._observe)

    def __len__(self) -> int:
        return len(self._observe)


@dataclass
class StepResult:
    obs: dict[str, torch.Tensor]  # after automatic resets
    reward: dict[str, torch.Tensor]  # (N,) per agent
    terminated: torch.Tensor  # (N,) bool: failed (or unstable); shared by every agent
    truncated: torch.Tensor  # (N,) bool: out of time or clip, not failed
    # Observations before the resets, to bootstrap truncated episodes from (`LazyObs`: computed
    # only if read, so the common step, with nothing truncated, observes once); None: not offered.
    final_obs: Mapping[str, torch.Tensor] | None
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
