"""Gait analysis from simulated (or reference) walking: events, cycles, curves, RMSE, work.

Pure functions over arrays, so each is tested against hand-made signals with known answers.
Conventions: joint angles in degrees with OpenSim signs (flexion, adduction, knee flexion and
ankle dorsiflexion positive); a gait cycle runs from one heel strike to the next of the same
foot and is resampled to 0-100 % in 101 points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from biomimic.motion.signals import runs

CYCLE_POINTS = 101


@dataclass
class GaitEvents:
    heel_strikes: np.ndarray  # frame indices where contact begins
    toe_offs: np.ndarray  # frame indices where contact ends
    contact: np.ndarray  # (T,) bool, after debouncing


def detect_events(
    force: np.ndarray, dt: float, on: float = 20.0, off: float = 10.0, min_phase_s: float = 0.08
) -> GaitEvents:
    """Heel strike and toe off of one foot from its vertical contact force (N).

    Contact starts when the force rises above `on` and ends when it falls below `off`
    (hysteresis, so a noisy force near one threshold does not chatter); contacts and swings
    shorter than `min_phase_s` are merged into their neighbours (a bounce is not a step). An
    event needs the phase before it: a foot already in contact at frame 0 has no heel strike there.
    """
    force = np.asarray(force, dtype=np.float64)
    contact = np.zeros(len(force), dtype=bool)
    state = False
    for t, f in enumerate(force):
        state = f > on if not state else f >= off
        contact[t] = state
    min_len = max(1, int(round(min_phase_s / dt)))
    for value in (False, True):  # drop short swings, then short contacts
        for start, end, v in runs(contact):
            if v == value and end - start < min_len and start > 0 and end < len(contact):
                contact[start:end] = not value
    edges = np.diff(contact.astype(np.int8))
    return GaitEvents(np.flatnonzero(edges == 1) + 1, np.flatnonzero(edges == -1) + 1, contact)


def cycles(heel_strikes: np.ndarray) -> list[tuple[int, int]]:
    """Consecutive heel strikes of one foot: [start, end) frame ranges of whole cycles."""
    hs = np.asarray(heel_strikes)
    return [(int(a), int(b)) for a, b in zip(hs[:-1], hs[1:], strict=True)]


def normalize_cycle(signal: np.ndarray, start: int, end: int, points: int = CYCLE_POINTS) -> np.ndarray:
    """`signal[start:end+1]` (the next heel strike included) resampled to `points` over 0-100 %."""
    seg = np.asarray(signal[start : end + 1], dtype=np.float64)
    src = np.linspace(0.0, 1.0, len(seg))
    return np.interp(np.linspace(0.0, 1.0, points), src, seg)


def cycle_curves(signal: np.ndarray, heel_strikes: np.ndarray, points: int = CYCLE_POINTS) -> np.ndarray:
    """(C, points) one row per whole cycle."""
    rows = [normalize_cycle(signal, a, b, points) for a, b in cycles(heel_strikes) if b < len(signal)]
    return np.array(rows).reshape(-1, points)


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def joint_work(torque: np.ndarray, angular_velocity: np.ndarray, dt: float) -> tuple[float, float]:
    """Positive and negative work (J) of a joint over a span: the integral of power P = tau * omega,
    split by sign (concentric vs eccentric)."""
    power = np.asarray(torque) * np.asarray(angular_velocity)
    return float(np.clip(power, 0, None).sum() * dt), float(np.clip(power, None, 0).sum() * dt)


@dataclass
class SpatioTemporal:
    cycles: int
    speed_m_s: float
    stride_length_m: float
    cadence_steps_min: float
    stance_fraction: float


def spatiotemporal(
    root_xy: np.ndarray, events: dict[str, GaitEvents], dt: float, forward: np.ndarray | None = None
) -> SpatioTemporal:
    """Speed over the whole span, stride length (root travel between heel strikes of the same
    foot), cadence (steps per minute: two per stride) and mean stance fraction."""
    forward = np.array([1.0, 0.0]) if forward is None else np.asarray(forward, dtype=np.float64)[:2]
    travel = (root_xy[-1] - root_xy[0]) @ forward
    speed = float(travel / (dt * max(1, len(root_xy) - 1)))
    strides, periods, stance = [], [], []
    for ev in events.values():
        for a, b in cycles(ev.heel_strikes):
            if b < len(root_xy):
                strides.append((root_xy[b] - root_xy[a]) @ forward)
                periods.append((b - a) * dt)
                stance.append(ev.contact[a:b].mean())
    n = len(strides)
    return SpatioTemporal(
        cycles=n,
        speed_m_s=speed,
        stride_length_m=float(np.mean(strides)) if n else float("nan"),
        cadence_steps_min=float(120.0 / np.mean(periods)) if n else float("nan"),
        stance_fraction=float(np.mean(stance)) if n else float("nan"),
    )
