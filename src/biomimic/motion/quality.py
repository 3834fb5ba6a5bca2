"""Ground-contact quality of a motion: penetration, floating support and stance-foot sliding."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from biomimic.motion.kinematics import collision_geoms, lowest_local_point

FOOT_BODIES = {"right": ("calcn_r", "toes_r", "talus_r"), "left": ("calcn_l", "toes_l", "talus_l")}


def foot_heights(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """(T, 2: right, left) height of each foot's lowest point above z = 0, per pose."""
    feet = [collision_geoms(model, prefixes) for prefixes in FOOT_BODIES.values()]
    data = mujoco.MjData(model)
    heights = np.empty((qpos.shape[0], 2))
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        for f, geoms in enumerate(feet):
            heights[t, f] = min(
                (data.geom_xpos[g] + data.geom_xmat[g].reshape(3, 3) @ lowest_local_point(model, data, g))[2]
                for g in geoms
            )
    return heights


def sole_markers(model: mujoco.MjModel, forward_axis: np.ndarray) -> dict[str, list[tuple[int, np.ndarray]]]:
    """Heel and two toe markers per foot, as (body id, position in that body's frame): the
    rearmost and foremost points of the sole at qpos0, and the forefoot sole point furthest to
    the side of the foremost one (two toe points keep a foot on its toes from turning about a
    single point). Used to pin contacts and to measure skating."""
    from biomimic.motion.kinematics import sole_samples

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    fwd = np.asarray(forward_axis, dtype=np.float64)
    markers = {}
    for side, prefixes in FOOT_BODIES.items():
        points, owners = [], []
        for g in collision_geoms(model, prefixes):
            pts = sole_samples(model, data, g)
            points.append(pts)
            owners += [int(model.geom_bodyid[g])] * len(pts)
        points, owners = np.concatenate(points), np.array(owners)
        sole = np.flatnonzero(points[:, 2] < points[:, 2].min() + 0.003)
        along = points[sole] @ fwd
        heel, toe = sole[np.argmin(along)], sole[np.argmax(along)]
        forefoot = sole[along > along.max() - 0.04]
        toe_side = forefoot[np.argmax(np.linalg.norm(np.cross(points[forefoot] - points[toe], fwd), axis=1))]
        markers[side] = []
        for i in (heel, toe, toe_side):
            b = owners[i]
            markers[side].append((int(b), data.xmat[b].reshape(3, 3).T @ (points[i] - data.xpos[b])))
    return markers


@dataclass
class ContactQuality:
    max_penetration_m: float  # deepest any foot goes below the floor
    max_support_float_m: float  # highest the lower foot is above the floor (walking has no flight)
    max_stance_float_m: float  # highest a foot in stance is above the floor
    max_stance_slide_m: float  # furthest a heel or toe marker moves while it touches the floor

    def as_dict(self) -> dict:
        return asdict(self)


def contact_quality(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    forward_axis: np.ndarray,
    stance: np.ndarray | None = None,
    contact_height: float = 0.01,
) -> ContactQuality:
    """Measure how well a walking motion respects a level floor at z = 0.

    `stance` (T, 2: right, left) marks the frames each foot is in stance, e.g. from the gait
    events of the source data; without it a foot is in stance while its lowest point is within
    `contact_height` of the floor. Sliding is foot skate as gait labs measure it: while a heel or
    toe marker is in stance and within `contact_height` of the floor, how far it moves from where
    it touched down.
    """
    height = foot_heights(model, qpos)
    if stance is None:
        stance = height < contact_height
    markers = sole_markers(model, forward_axis)
    data = mujoco.MjData(model)
    count = len(markers["right"])
    marker_pos = np.empty((qpos.shape[0], 2, count, 3))
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        for f, side in enumerate(FOOT_BODIES):
            for k, (b, local) in enumerate(markers[side]):
                marker_pos[t, f, k] = data.xpos[b] + data.xmat[b].reshape(3, 3) @ local
    slide_max = 0.0
    for f in range(2):
        for k in range(count):
            touch = None
            for t in range(qpos.shape[0]):
                if stance[t, f] and marker_pos[t, f, k, 2] < contact_height:
                    if touch is None:
                        touch = marker_pos[t, f, k, :2]
                    slide_max = max(slide_max, float(np.linalg.norm(marker_pos[t, f, k, :2] - touch)))
                else:
                    touch = None
    return ContactQuality(
        max_penetration_m=float(max(0.0, -height.min())),
        max_support_float_m=float(max(0.0, height.min(axis=1).max())),
        max_stance_float_m=float(max(0.0, np.where(stance, height, 0.0).max())),
        max_stance_slide_m=slide_max,
    )
