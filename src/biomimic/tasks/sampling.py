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
    def __init__(
        self,
        num_clips: int,
        mode: str = "adaptive",
        floor: float = 0.05,
        smoothing: float = 0.1,
        generator: torch.Generator | None = None,
    ):
        if mode not in SAMPLING_MODES:
            raise ConfigError(f"sampling must be one of {SAMPLING_MODES}, got {mode!r}")
        self.mode = mode
        self.floor = floor
        self.smoothing = smoothing
        self.generator = generator
        # Unknown clips count as hard: every clip is tried early on.
        self.failure_rate = torch.ones(num_clips)

    def weights(self) -> torch.Tensor:
        if self.mode == "uniform":
            return torch.ones_like(self.failure_rate)
        return self.floor + self.failure_rate

    def probabilities(self) -> torch.Tensor:
        w = self.weights()
        return w / w.sum()

    def sample(self, count: int) -> torch.Tensor:
        if len(self.failure_rate) == 1:
            return torch.zeros(count, dtype=torch.long)
        return torch.multinomial(self.weights(), count, replacement=True, generator=self.generator)

    def update(self, clips: torch.Tensor, failed: torch.Tensor) -> None:
        """Fold in finished episodes: `failed` is True for an early termination."""
        if len(clips) == 0:
            return
        clips, failed = clips.cpu(), failed.cpu().float()
        n = len(self.failure_rate)
        count = torch.bincount(clips, minlength=n).float()
        fails = torch.bincount(clips, weights=failed, minlength=n)
        seen = count > 0
        rate = fails[seen] / count[seen]
        self.failure_rate[seen] += self.smoothing * (rate - self.failure_rate[seen])
