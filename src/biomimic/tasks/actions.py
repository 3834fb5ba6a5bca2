"""From a policy's actions in [-1, 1] to the simulator's controls, for the tasks of one body and
of a pair alike.

'absolute' (every body): `ctrl = low + (high - low) clip(0.5 + 0.5 a, 0, 1)`: muscle
excitations in [0, 1], joint-angle targets across the joint's range for a PD actuator.
'reference' (PD position actuators only): the target is the reference's joint angle at the frame
the step reaches plus `scale * (high - low) / 2 * a`, clipped to the range. A policy then starts
from playing the reference back through its PD loops and learns the corrections that keep it up,
the residual form that tracking work uses where samples are few (an action of 0 is the
reference, not the middle of every joint's range).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from biomimic.bodies.registry import action_ranges
from biomimic.errors import ConfigError

ACTION_MODES = ("absolute", "reference")


def check_action_mode(mode: str, scale: float) -> None:
    if mode not in ACTION_MODES:
        raise ConfigError(f"action_mode must be one of {ACTION_MODES}, got {mode!r}")
    if mode == "reference" and not 0.0 < scale <= 1.0:
        raise ConfigError(f"action_scale must be in (0, 1] (a fraction of each joint's half range), got {scale}")


def actuated_columns(model: mujoco.MjModel, actuators: np.ndarray, qpos_columns: np.ndarray, body: str) -> np.ndarray:
    """Where in `qpos_columns` (one body's qpos columns of the scene) each actuator's joint angle
    is: the reference's column a 'reference' action adds to. Only PD position actuators on hinge
    or slide joints have one; anything else (a muscle, a tendon, a free joint) is refused by name."""
    columns = {int(c): k for k, c in enumerate(qpos_columns)}
    out = []
    for a in actuators:
        name = model.actuator(int(a)).name
        position = int(model.actuator_gaintype[a]) == mujoco.mjtGain.mjGAIN_FIXED and model.actuator_biasprm[a, 1] < 0
        joint = int(model.actuator_trnid[a, 0])
        on_joint = int(model.actuator_trntype[a]) == mujoco.mjtTrn.mjTRN_JOINT and int(model.jnt_type[joint]) in (
            mujoco.mjtJoint.mjJNT_HINGE,
            mujoco.mjtJoint.mjJNT_SLIDE,
        )
        if int(model.actuator_dyntype[a]) == mujoco.mjtDyn.mjDYN_MUSCLE or not (position and on_joint):
            raise ConfigError(
                f"action_mode 'reference' needs PD position actuators on hinge or slide joints; {body}'s "
                f"actuator {name!r} is not one (use action_mode 'absolute')"
            )
        out.append(columns[int(model.jnt_qposadr[joint])])
    return np.asarray(out, dtype=np.int64)


@dataclass
class ActionMap:
    """One body's actions to its controls. `columns`: `actuated_columns`, for 'reference' only."""

    low: torch.Tensor
    span: torch.Tensor
    mode: str = "absolute"
    scale: float = 0.5
    columns: torch.Tensor | None = None

    def controls(self, actions: torch.Tensor, ref_qpos: torch.Tensor | None = None) -> torch.Tensor:
        """`ref_qpos`: (N, body nq) the reference pose at the frame the step reaches ('reference')."""
        if self.mode == "absolute":
            return self.low + self.span * (0.5 + 0.5 * actions).clamp(0.0, 1.0)
        target = ref_qpos[:, self.columns] + 0.5 * self.scale * self.span * actions.clamp(-1.0, 1.0)
        return torch.minimum(torch.maximum(target, self.low), self.low + self.span)

    def controls_at(self, actions: torch.Tensor, ref, frame: torch.Tensor, clip: torch.Tensor) -> torch.Tensor:
        """The controls of a step that reaches `frame` of `clip` in `ref` (a `Reference`), which
        is read only where the mode adds to it."""
        ahead = ref.at(frame, clip, ("qpos",)).qpos if self.mode == "reference" else None
        return self.controls(actions, ahead)


def action_map(model: mujoco.MjModel, actuators, qpos, cfg, body: str, device) -> ActionMap:
    """The map of one body of a scene: `actuators` and `qpos` its columns (index arrays or slices),
    `cfg` a task config (its `action_mode` and `action_scale`)."""
    mode, scale = cfg.action_mode, cfg.action_scale
    actuators, qpos = np.arange(model.nu)[actuators], np.arange(model.nq)[qpos]
    ranges = torch.as_tensor(action_ranges(model, actuators), dtype=torch.float32, device=device)
    columns = None
    if mode == "reference":
        columns = torch.as_tensor(actuated_columns(model, actuators, qpos, body), device=device)
    return ActionMap(ranges[:, 0], ranges[:, 1] - ranges[:, 0], mode, scale, columns)
