"""Small helpers over 1-D signals shared by retargeting and gait analysis."""

from __future__ import annotations

import numpy as np


def runs(flags: np.ndarray) -> list[tuple[int, int, bool]]:
    """(start, end, value) of each run of equal values, end exclusive."""
    flags = np.asarray(flags, dtype=bool)
    if len(flags) == 0:
        return []
    change = np.flatnonzero(np.diff(flags.astype(np.int8))) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(flags)]])
    return [(int(a), int(b), bool(flags[a])) for a, b in zip(starts, ends, strict=True)]


def true_runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each run of True."""
    return [(a, b) for a, b, v in runs(flags) if v]


def smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing (sigma in samples), edges held."""
    radius = int(3 * sigma)
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    return np.convolve(np.pad(x, radius, mode="edge"), k, mode="valid")


def resample_grid(num_frames: int, src_fps: float, fps: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Linear resampling of a non-cyclic sequence: for each output frame, the source frame `i0`
    before it and the weight `w` of the one after, and the output length (the last output
    frame is the last one inside the source span)."""
    n = max(2, int(np.floor((num_frames - 1) * fps / src_fps + 1e-9)) + 1)
    t = np.arange(n) * src_fps / fps
    i0 = np.minimum(np.floor(t).astype(int), num_frames - 2)
    return i0, t - i0, n


def low_pass(x: np.ndarray, dt: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase low-pass along time (axis 0) with its -3 dB point at `cutoff_hz`: a Gaussian
    (`smooth`), as numpy has no filter design for the Butterworth gait labs use. 0: unfiltered."""
    x = np.asarray(x, dtype=np.float64)
    if cutoff_hz <= 0:
        return x
    sigma = 0.1325 / (cutoff_hz * dt)  # a Gaussian's -3 dB frequency is 0.1325 / sigma
    return np.apply_along_axis(smooth, 0, x, sigma)
