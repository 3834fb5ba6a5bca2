"""The embodiment registry: every body a task can use, built with MjSpec from packaged models.

A body is an `MjSpec` (no floor, no lights: the scene adds those) plus the metadata a task
needs and that a raw model does not state: which sites are tracked, which sensors are foot
contacts, which joints are independent coordinates and which direction is forward.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from biomimic.errors import UnknownBodyError


@dataclass(frozen=True)
class BodyInfo:
    """Static description of an embodiment."""

    name: str
    description: str
    source: str
    build: Callable[[], mujoco.MjSpec]
    # (new site name, body it is attached to): added at the body origin, i.e. the joint centre.
    mimic_sites: tuple[tuple[str, str], ...]
    foot_sensors: tuple[str, ...] = ()
    # Direction the body faces in its own frame at qpos0.
    forward_axis: tuple[float, float, float] = (0.0, -1.0, 0.0)
    joint_groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    # Sign that maps an OpenSim coordinate (e.g. knee flexion positive) onto this model's joint.
    opensim_signs: dict[str, float] = field(default_factory=dict)


def _quiet(fn: Callable[[], mujoco.MjSpec]) -> Callable[[], mujoco.MjSpec]:
    def wrapper() -> mujoco.MjSpec:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # myo_sim warns about empty attach prefixes
            return fn()

    return wrapper


def _strip_world(spec: mujoco.MjSpec) -> None:
    """Remove the package's own floor and decor so the scene builder owns the environment."""
    for geom in list(spec.worldbody.geoms):
        spec.delete(geom)
    for light in list(spec.worldbody.lights):
        spec.delete(light)


def _lock_joints(spec: mujoco.MjSpec, names: tuple[str, ...]) -> None:
    """Weld joints at their reference angle by deleting them (and sensors that read them)."""
    for sensor in list(spec.sensors):
        if sensor.objname in names:
            spec.delete(sensor)
    for name in names:
        spec.delete(spec.joint(name))


def _remove_muscles(spec: mujoco.MjSpec, names: tuple[str, ...]) -> None:
    for name in names:
        spec.delete(spec.actuator(name))
        spec.delete(spec.tendon(f"{name}_tendon"))


@_quiet
def _build_legs22() -> mujoco.MjSpec:
    import myo_sim

    spec = myo_sim.load_spec("myolegs26")
    _strip_world(spec)
    _remove_muscles(spec, ("edl_r", "fdl_r", "edl_l", "fdl_l"))
    _lock_joints(spec, ("hip_rotation_r", "hip_rotation_l", "mtp_angle_r", "mtp_angle_l"))
    return spec


@_quiet
def _build_myolegs() -> mujoco.MjSpec:
    import myo_sim

    spec = myo_sim.load_spec("myolegs")
    _strip_world(spec)
    return spec


def _musclemimic(name: str) -> Callable[[], mujoco.MjSpec]:
    @_quiet
    def build() -> mujoco.MjSpec:
        import musclemimic_models

        spec = mujoco.MjSpec.from_file(str(musclemimic_models.get_xml_path(name)))
        _strip_world(spec)
        return spec

    return build


_LEG_SITES = tuple(
    (f"mimic_{part}_{side}", f"{bone}_{side}")
    for side in ("r", "l")
    for part, bone in (("hip", "femur"), ("knee", "tibia"), ("ankle", "talus"), ("toe", "toes"))
)
_LEG_GROUPS = {
    side_name: tuple(f"{j}_{side}" for j in ("hip_flexion", "hip_adduction", "knee_angle", "ankle_angle"))
    for side, side_name in (("r", "right_leg"), ("l", "left_leg"))
}
_ARM_SITES = tuple(
    (f"mimic_{part}_{side}", f"{bone}_{side}")
    for side in ("r", "l")
    for part, bone in (("shoulder", "humerus"), ("elbow", "ulna"), ("hand", "lunate"))
)

BODIES: dict[str, BodyInfo] = {
    info.name: info
    for info in (
        BodyInfo(
            name="legs22",
            description="22 muscles, 14 DoF legs with a passive torso (the thesis model in 3-D)",
            source="myo-sim myolegs26 minus EDL/FDL, hip rotation and MTP locked",
            build=_build_legs22,
            mimic_sites=(("mimic_pelvis", "pelvis"),) + _LEG_SITES,
            foot_sensors=("r_foot", "r_toes", "l_foot", "l_toes"),
            joint_groups=_LEG_GROUPS,
            opensim_signs={"knee_angle_r": -1.0, "knee_angle_l": -1.0, "hip_adduction_l": -1.0},
        ),
        BodyInfo(
            name="myolegs",
            description="80-muscle bilateral legs with a passive torso (Rajagopal-based)",
            source="myo-sim myolegs",
            build=_build_myolegs,
            mimic_sites=(("mimic_pelvis", "pelvis"),) + _LEG_SITES,
            foot_sensors=("r_foot", "r_toes", "l_foot", "l_toes"),
            joint_groups=_LEG_GROUPS,
        ),
        BodyInfo(
            name="myofullbody",
            description="MyoFullBody: 416 muscles, free root, legs, torso, arms and hands",
            source="musclemimic-models myofullbody",
            build=_musclemimic("myofullbody"),
            mimic_sites=(
                ("mimic_pelvis", "pelvis"),
                ("mimic_torso", "torso"),
                ("mimic_head", "head"),
            )
            + _ARM_SITES
            + _LEG_SITES,
            foot_sensors=(),
            joint_groups=_LEG_GROUPS,
        ),
        BodyInfo(
            name="bimanual",
            description="MyoBimanualArm: 126 muscles, fixed thorax, two arms and hands",
            source="musclemimic-models bimanual",
            build=_musclemimic("bimanual"),
            mimic_sites=_ARM_SITES,
        ),
    )
}


def body_info(name: str) -> BodyInfo:
    try:
        return BODIES[name]
    except KeyError:
        raise UnknownBodyError(f"unknown body {name!r}; registered bodies: {', '.join(BODIES)}") from None


def add_mimic_sites(spec: mujoco.MjSpec, info: BodyInfo) -> None:
    for site_name, body_name in info.mimic_sites:
        body = spec.body(body_name)
        if body is None:
            raise UnknownBodyError(f"body {info.name!r}: mimic site {site_name!r} needs body {body_name!r}")
        body.add_site(name=site_name, size=[0.02, 0.0, 0.0], rgba=[0.1, 0.8, 0.2, 0.5], group=4)


def independent_joints(model: mujoco.MjModel) -> list[int]:
    """Joints that are not driven by a joint-equality constraint (the model's true coordinates)."""
    dependent = {int(model.eq_obj1id[i]) for i in range(model.neq) if model.eq_type[i] == mujoco.mjtEq.mjEQ_JOINT}
    return [j for j in range(model.njnt) if j not in dependent]


def degrees_of_freedom(model: mujoco.MjModel) -> int:
    dofs_per_type = {0: 6, 1: 3, 2: 1, 3: 1}
    return sum(dofs_per_type[int(model.jnt_type[j])] for j in independent_joints(model))


def has_free_root(model: mujoco.MjModel) -> bool:
    return model.njnt > 0 and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE


def muscle_ids(model: mujoco.MjModel) -> np.ndarray:
    return np.flatnonzero(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_MUSCLE)
