"""Muscle paths coloured by activation, the same in the video and the web viewer: blue at rest,
red at full activation (MuJoCo draws every tendon in its own fixed colour)."""

from __future__ import annotations

import mujoco
import numpy as np

REST = np.array([0.2, 0.25, 0.9])
ACTIVE = np.array([1.0, 0.25, 0.2])


def muscle_tendons(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(tendon ids, activation columns): the tendon each muscle pulls, and where its activation is."""
    tendons, columns = [], []
    for a in range(model.nu):
        muscle = model.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE and model.actuator_actadr[a] >= 0
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON and muscle:
            tendons.append(int(model.actuator_trnid[a, 0]))
            columns.append(int(model.actuator_actadr[a]))
    return np.asarray(tendons, dtype=int), np.asarray(columns, dtype=int)


def activation_rgb(level: np.ndarray) -> np.ndarray:
    """(N, 3) colours in [0, 1] of activations `level` (N,)."""
    level = np.clip(np.asarray(level, dtype=float), 0.0, 1.0)[:, None]
    return (1.0 - level) * REST + level * ACTIVE


def colour_muscles(model: mujoco.MjModel, act: np.ndarray) -> None:
    """Set the model's muscle tendon colours from activations `act` (na,), for the next render."""
    tendons, columns = muscle_tendons(model)
    if len(tendons):
        model.tendon_rgba[tendons, :3] = activation_rgb(act[columns])
