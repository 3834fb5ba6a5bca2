"""Which clip of a motion library an episode starts from.

Adaptive sampling (as in the MuscleMimic/PHC line of work): each clip's recent failure rate is
tracked, and clips are drawn in proportion to `floor + failure rate`, so the policy spends its
time on what it cannot yet do while solved clips still come up (the floor keeps them from
being forgotten). Uniform sampling is the control.
"""

from __future__ import annotations

import torch

from biomimic.errors import ConfigError

SAMPLING_MODES = ("adaptive", "uniform")


class ClipSampler:
    """Failure rates per clip (or clip segment), on the task's device: sampling and updates are
    tensor operations over the whole batch, with no host round trip."""

    def __init__(
        self,
        num_clips: int,
        mode: str = "adaptive",
        floor: float = 0.05,
        smoothing: float = 0.1,
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
    ):
        if mode not in SAMPLING_MODES:
            raise ConfigError(f"sampling must be one of {SAMPLING_MODES}, got {mode!r}")
        self.mode = mode
        self.floor = floor
        self.smoothing = smoothing
        self.generator = generator
        self.device = torch.device(device)
        # Unknown clips count as hard: every clip is tried early on.
        self.failure_rate = torch.ones(num_clips, device=self.device)

    @property
    def choices(self) -> int:
        return len(self.failure_rate)

    def weights(self) -> torch.Tensor:
        if self.mode == "uniform":
            return torch.ones_like(self.failure_rate)
        return self.floor + self.failure_rate

    def probabilities(self) -> torch.Tensor:
        w = self.weights()
        return w / w.sum()

    def sample(self, count: int) -> torch.Tensor:
        if len(self.failure_rate) == 1:
            return torch.zeros(count, dtype=torch.long, device=self.device)
        return torch.multinomial(self.weights(), count, replacement=True, generator=self.generator)

    def update(self, clips: torch.Tensor, failed: torch.Tensor, ended: torch.Tensor | None = None) -> None:
        """Fold in finished episodes: `failed` is True for an early termination; with `ended`
        (a mask over the batch), only those rows are episodes that finished."""
        n = len(self.failure_rate)
        ended = torch.ones_like(failed, dtype=torch.bool) if ended is None else ended
        count = torch.bincount(clips, weights=ended.float(), minlength=n)
        fails = torch.bincount(clips, weights=(failed & ended).float(), minlength=n)
        rate = fails / count.clamp_min(1.0)
        step = torch.where(count > 0, self.smoothing * (rate - self.failure_rate), 0.0)
        self.failure_rate += step


def checked_starts(
    starts: torch.Tensor | None, clips: torch.Tensor | None, lengths: torch.Tensor, num_envs: int
) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """A reset's explicit start frames (and clips) as long tensors on `lengths`' device, or a
    ConfigError naming what is wrong: one clip index per environment, only beside starts, and
    each start a frame of its clip (of the first clip when no clips are given)."""
    device = lengths.device
    if clips is not None:
        clips = torch.as_tensor(clips, dtype=torch.long, device=device)
        known = clips.shape == (num_envs,) and 0 <= clips.min() and clips.max() < len(lengths)
        if starts is None or not known:
            raise ConfigError(f"clips must be {num_envs} indices in [0, {len(lengths)}) beside starts")
    if starts is not None:
        starts = torch.as_tensor(starts, dtype=torch.long, device=device)
        length = lengths[0 if clips is None else clips].expand(num_envs)
        if starts.shape != (num_envs,) or starts.min() < 0 or (starts >= length).any():
            raise ConfigError(f"starts must be {num_envs} frames within their clips, got {starts.tolist()}")
    return starts, clips
