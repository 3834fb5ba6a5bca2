"""Named observations: a task's observation is a list of named terms, concatenated in order,
and its `ObsLayout` ((name, size) pairs) travels with every checkpoint.

Whatever reads an observation by position (the symmetry loss's mirror map, a policy widened
for new inputs, a viewer) reads it through the layout, so a term added, moved or renamed
cannot silently shift the meaning of another term's columns.

Each term's mirror kind (how it maps under a left-right reflection) is declared with the term
itself (`tasks/terms.ObsTerm`), so the mirror map is built from the same list the observation is.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from biomimic.errors import CheckpointError, ConfigError


@dataclass(frozen=True)
class ObsLayout:
    """The observation's terms in order, each with its column count."""

    terms: tuple[tuple[str, int], ...]

    def __post_init__(self) -> None:
        names = [n for n, _ in self.terms]
        if len(set(names)) != len(names):
            raise ConfigError(f"observation terms must have distinct names, got {names}")

    @property
    def size(self) -> int:
        return sum(size for _, size in self.terms)

    @property
    def names(self) -> list[str]:
        return [n for n, _ in self.terms]

    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.terms:
            out[name] = slice(start, start + size)
            start += size
        return out

    def prefix(self, size: int) -> ObsLayout | None:
        """The leading terms that take exactly `size` columns, if a term boundary falls there."""
        total = 0
        for k, (_, n) in enumerate(self.terms):
            if total == size:
                return ObsLayout(self.terms[:k])
            total += n
        return self if total == size else None

    def to_json(self) -> list[list]:
        return [[name, size] for name, size in self.terms]

    @staticmethod
    def from_json(data) -> ObsLayout:
        return ObsLayout(tuple((str(name), int(size)) for name, size in data))

    @staticmethod
    def of(parts: list[tuple[str, torch.Tensor]]) -> ObsLayout:
        return ObsLayout(tuple((name, int(t.shape[1])) for name, t in parts))


def concat(parts: list[tuple[str, torch.Tensor]]) -> torch.Tensor:
    return torch.cat([t for _, t in parts], dim=1)


def checkpoint_layout(state: dict, task_layout: ObsLayout) -> ObsLayout:
    """The layout a checkpoint's policy was trained on. Checkpoints written before layouts were
    stored (the shipped `legs22-walk`, `walk-level`, `walk-rough`) record only a size; their
    terms were this task's leading ones, so the layout is the prefix of that size."""
    if state.get("obs_layout") is not None:
        return ObsLayout.from_json(state["obs_layout"])
    old = task_layout.prefix(int(state["obs_dim"]))
    if old is None:
        raise CheckpointError(
            f"the policy takes {state['obs_dim']} observations with no recorded layout, and this task's "
            f"{task_layout.size} ({', '.join(task_layout.names)}) do not start with that many"
        )
    return old


def column_map(old: ObsLayout, new: ObsLayout) -> tuple[torch.Tensor, torch.Tensor]:
    """(new columns, old columns) that carry the same term, matched by name anywhere in the
    layouts. Terms only the new layout has are left out (they start at zero weight); a term the
    policy relied on that the task no longer has, or one whose size changed, is an error."""
    old_slices, new_slices = old.slices(), new.slices()
    dropped = [n for n in old.names if n not in new_slices]
    if dropped:
        raise CheckpointError(f"the policy was trained on inputs this task does not have: {', '.join(dropped)}")
    old_size, new_size = dict(old.terms), dict(new.terms)
    resized = [f"{n} ({old_size[n]} -> {new_size[n]})" for n in old.names if old_size[n] != new_size[n]]
    if resized:
        raise CheckpointError(f"inputs changed size since the policy was trained: {', '.join(resized)}")
    new_cols = [torch.arange(new_slices[n].start, new_slices[n].stop) for n in old.names]
    old_cols = [torch.arange(old_slices[n].start, old_slices[n].stop) for n in old.names]
    return torch.cat(new_cols), torch.cat(old_cols)
