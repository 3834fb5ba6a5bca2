"""An impaired (or heavier) person as data: factors on one entity's PD gains, torque caps and
body masses, per environment, for the simulator's `DynamicsScales` (AssistMimic's recipient
weakness kappa). The body model stays the one built from the person's height and mass."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated

import mujoco
import numpy as np
import tyro

from biomimic.bodies.entity import EntityIndex
from biomimic.bodies.humanoid import JOINT_GROUPS, joint_group
from biomimic.errors import ConfigError
from biomimic.sim.base import DynamicsScales

ALL = "all"  # a key of `gain` / `torque_limit` that stands for every joint group
LOWER_BODY = ("hips", "knees", "ankles", "toes")


def group_table(groups: str) -> dict[str, float]:
    """A per-joint-group table from the command line: `GROUP=VALUE,...` ('' for none)."""
    out = {}
    for part in filter(None, (p.strip() for p in groups.split(","))):
        name, _, value = part.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = float("nan")
        if not np.isfinite(number):
            raise ConfigError(f"impairment table entry {part!r} is not GROUP=NUMBER (e.g. hips=20,trunk=40)")
        out[name.strip()] = number
    return out


# On the command line a table is one `GROUP=VALUE,...` argument (tyro would otherwise offer only
# the keys of the default table: no way to cap the hips of a recipient whose default caps 'all').
GroupTable = Annotated[dict[str, float], tyro.conf.arg(constructor=group_table)]


@dataclass
class Impairment:
    """How much weaker or heavier a person is than the body built for them."""

    mass: float = 1.0
    """Factor on every body's mass and inertia."""
    gain: GroupTable = field(default_factory=dict)
    """Joint group (`bodies.humanoid.JOINT_GROUPS`, or 'all') -> factor on its PD gains; on the
    command line `--task.impairment.gain.groups hips=0.5,knees=0.5` ('' for none)."""
    torque_limit: GroupTable = field(default_factory=dict)
    """Joint group (or 'all') -> the most torque its actuators may give (N m), where that is
    less than the body's own cap; `--task.impairment.torque-limit.groups hips=20,trunk=40`."""

    def check(self) -> None:
        known = set(JOINT_GROUPS) | {ALL}
        for what, table in (("gain", self.gain), ("torque_limit", self.torque_limit)):
            unknown = sorted(set(table) - known)
            if unknown:
                raise ConfigError(f"impairment {what} names {unknown}; joint groups: {', '.join(sorted(known))}")
            bad = {k: v for k, v in table.items() if not (np.isfinite(v) and v > 0)}
            if bad:
                raise ConfigError(f"impairment {what} values must be positive, got {bad}")
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ConfigError(f"impairment mass must be a positive factor, got {self.mass}")

    def for_group(self, table: dict[str, float], group: str, default: float) -> float:
        return table.get(group, table.get(ALL, default))


# AssistMimic's public configuration (mass x0.7, lower-body gains x0.5, torques capped at 80 N m)
# and its HHI-Assist setting (hips 20 N m, trunk 40 N m).
PUBLIC = Impairment(mass=0.7, gain={g: 0.5 for g in LOWER_BODY}, torque_limit={ALL: 80.0})
HHI_ASSIST = Impairment(torque_limit={"hips": 20.0, "trunk": 40.0})


def actuator_groups(model: mujoco.MjModel, entity: EntityIndex) -> list[str]:
    """The joint group of each of the entity's actuators (named `<prefix><body>_<axis>`)."""
    ids = np.arange(model.nu)[entity.actuators]
    return [joint_group(model.actuator(int(a)).name.removeprefix(entity.prefix).rsplit("_", 1)[0]) for a in ids]


def impairment_scales(
    model: mujoco.MjModel, entity: EntityIndex, per_env: Sequence[Impairment], base: DynamicsScales | None = None
) -> DynamicsScales:
    """The scene's dynamics scales with `per_env[i]` applied to `entity` in environment i (the
    other entities as in `base`, or as built)."""
    n = len(per_env)
    gain = np.ones((n, model.nu)) if base is None else np.array(base.gain, dtype=np.float64)
    force = np.ones((n, model.nu)) if base is None else np.array(base.force, dtype=np.float64)
    mass = np.ones((n, model.nbody)) if base is None or base.mass is None else np.array(base.mass, dtype=np.float64)
    actuators = np.arange(model.nu)[entity.actuators]
    groups = actuator_groups(model, entity)
    caps = model.actuator_forcerange[actuators, 1]
    bodies = [b for b in range(model.nbody) if model.body(b).name.startswith(entity.prefix)]
    for i, imp in enumerate(per_env):
        imp.check()
        gain[i, actuators] = [imp.for_group(imp.gain, g, 1.0) for g in groups]
        limits = np.array([imp.for_group(imp.torque_limit, g, np.inf) for g in groups])
        force[i, actuators] = np.minimum(1.0, limits / caps)
        mass[i, bodies] = imp.mass
    return DynamicsScales(gain, force, mass)
