"""Entities: the named bodies of a scene, and where each one's parts sit in the compiled model.

A scene is built from entities, each a registered body attached under a name prefix
(`supporter/`, `recipient/`); a scene of one body is one entity with an empty prefix. An
`EntityIndex` finds an entity's joints, root, actuators, activations, mimic sites and foot
sensors by that prefix, so a task reads "this entity's root" or "its joints" instead of fixed
columns of `qpos`, and two humanoids in one world are two indices over the same arrays.

Addresses come in two frames: *scene* addresses (columns of the simulator's arrays) and
*local* ones (columns of the entity's own body model, the layout of its `Motion`s). A
contiguous run of addresses is kept as a slice, so a single-body scene reads views, not copies.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from biomimic.bodies.registry import BodyInfo, independent_joints
from biomimic.errors import ConfigError

SCALAR_JOINT_TYPES = (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE))


def as_index(addresses) -> slice | np.ndarray:
    """A slice when the addresses are one increasing run (indexing then gives a view)."""
    a = np.asarray(addresses, dtype=np.int64)
    if len(a) and np.array_equal(a, np.arange(a[0], a[0] + len(a))):
        return slice(int(a[0]), int(a[0]) + len(a))
    return a


def free_root(model: mujoco.MjModel, joints: list[int]) -> tuple[int, int] | None:
    """(qpos, qvel) address of the free joint among `joints`, None for a body fixed to the world."""
    free = [j for j in joints if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)]
    if len(free) > 1:
        raise ConfigError(f"an entity has one root, found free joints {[model.joint(j).name for j in free]}")
    return (int(model.jnt_qposadr[free[0]]), int(model.jnt_dofadr[free[0]])) if free else None


def _joint_addresses(model: mujoco.MjModel, joints: list[int]) -> tuple[np.ndarray, np.ndarray]:
    width = {0: (7, 6), 1: (4, 3), 2: (1, 1), 3: (1, 1)}
    qadr, vadr = [], []
    for j in joints:
        nq, nv = width[int(model.jnt_type[j])]
        qadr += range(int(model.jnt_qposadr[j]), int(model.jnt_qposadr[j]) + nq)
        vadr += range(int(model.jnt_dofadr[j]), int(model.jnt_dofadr[j]) + nv)
    return np.asarray(qadr, dtype=np.int64), np.asarray(vadr, dtype=np.int64)


@dataclass
class EntityIndex:
    """One entity's parts in a compiled scene (ids and addresses), found by its name prefix."""

    name: str
    prefix: str
    info: BodyInfo
    qpos: slice | np.ndarray  # scene qpos columns of the entity, in its body's own order
    qvel: slice | np.ndarray
    actuators: slice | np.ndarray  # scene actuator ids: the columns of ctrl it drives
    act: slice | np.ndarray  # scene activation columns of those actuators
    site_ids: np.ndarray  # scene ids of its mimic sites, in the registry's order
    foot_sensor_adr: np.ndarray  # scene sensordata columns of its foot touch sensors
    site_rows: slice = field(default_factory=lambda: slice(0, 0))  # its rows of the simulator's tracked sites
    foot_rows: slice = field(default_factory=lambda: slice(0, 0))  # its columns of the simulator's foot forces
    # Local addresses (columns of the entity's own qpos / qvel, as `SimState.entity` gives them).
    root_q: int | None = None  # free joint: position at root_q..+3, quaternion at root_q+3..+7
    root_v: int | None = None  # free joint: linear velocity at root_v..+3 (world), angular +3..+6 (local)
    joint_q: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # independent hinges/slides
    joint_v: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    joint_names: list[str] = field(default_factory=list)

    @staticmethod
    def of(model: mujoco.MjModel, name: str, prefix: str, info: BodyInfo) -> EntityIndex:
        joints = [j for j in range(model.njnt) if model.joint(j).name.startswith(prefix)]
        if not joints:
            raise ConfigError(f"the scene has no joints of entity {name!r} (prefix {prefix!r})")
        qadr, vadr = _joint_addresses(model, joints)
        local_q = {int(a): k for k, a in enumerate(qadr)}
        local_v = {int(a): k for k, a in enumerate(vadr)}
        root = free_root(model, joints)
        own = set(joints)
        scalar = [j for j in independent_joints(model) if j in own and int(model.jnt_type[j]) in SCALAR_JOINT_TYPES]
        actuators = [a for a in range(model.nu) if model.actuator(a).name.startswith(prefix)]
        act = [int(model.actuator_actadr[a]) + k for a in actuators for k in range(int(model.actuator_actnum[a]))]
        sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, prefix + s) for s, _ in info.mimic_sites]
        sensors = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, prefix + s) for s in info.foot_sensors]
        missing = [s for (s, _), i in zip(info.mimic_sites, sites, strict=True) if i < 0]
        missing += [s for s, i in zip(info.foot_sensors, sensors, strict=True) if i < 0]
        if missing:
            raise ConfigError(f"entity {name!r} lacks {missing} in the scene (prefix {prefix!r})")
        return EntityIndex(
            name=name,
            prefix=prefix,
            info=info,
            qpos=as_index(qadr),
            qvel=as_index(vadr),
            actuators=as_index(actuators),
            act=as_index(act),
            site_ids=np.asarray(sites, dtype=np.int64),
            foot_sensor_adr=np.asarray([model.sensor_adr[s] for s in sensors], dtype=np.int64),
            root_q=None if root is None else local_q[root[0]],
            root_v=None if root is None else local_v[root[1]],
            joint_q=np.asarray([local_q[int(model.jnt_qposadr[j])] for j in scalar], dtype=np.int64),
            joint_v=np.asarray([local_v[int(model.jnt_dofadr[j])] for j in scalar], dtype=np.int64),
            joint_names=[model.joint(j).name.removeprefix(prefix) for j in scalar],
        )

    @property
    def free_root(self) -> bool:
        return self.root_q is not None

    @property
    def num_actuators(self) -> int:
        a = self.actuators
        return a.stop - a.start if isinstance(a, slice) else len(a)

    def in_simulator(self, site_start: int, foot_start: int) -> EntityIndex:
        """This index with its rows of the simulator's tracked-site and foot-force lists."""
        self.site_rows = slice(site_start, site_start + len(self.site_ids))
        self.foot_rows = slice(foot_start, foot_start + len(self.foot_sensor_adr))
        return self
