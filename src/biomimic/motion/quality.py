"""Motion quality: ground contact of reference walks, and the per-clip report of a retargeted clip."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from biomimic.bodies.registry import independent_joints
from biomimic.motion.kinematics import (
    SCALAR_JOINTS,
    collision_geoms,
    deepest_self_penetration,
    finite_difference_qvel,
    lowest_local_point,
    self_collision_pairs,
)
from biomimic.motion.signals import true_runs

GRAVITY = 9.81

# Each foot's body-name prefixes, right then left: the myo models' and BioMimic's humanoid's.
FOOT_BODIES = {"right": ("calcn_r", "toes_r", "talus_r"), "left": ("calcn_l", "toes_l", "talus_l")}
HUMANOID_FEET = {"right": ("r_ankle", "r_toe"), "left": ("l_ankle", "l_toe")}


def foot_bodies(model: mujoco.MjModel) -> dict[str, tuple[str, ...]]:
    """The model's feet (`FOOT_BODIES` or `HUMANOID_FEET`, whichever it has); {} without feet."""
    for feet in (FOOT_BODIES, HUMANOID_FEET):
        if all(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names[0]) >= 0 for names in feet.values()):
            return feet
    return {}


def has_feet(body) -> bool:
    """A free-root body with feet: one that stands on the floor (and whose retargeting pins them)."""
    return body.free_root and bool(foot_bodies(body.model))


def foot_heights(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """(T, 2: right, left) height of each foot's lowest point above z = 0, per pose."""
    feet = [collision_geoms(model, prefixes) for prefixes in foot_bodies(model).values()]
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
    for side, prefixes in foot_bodies(model).items():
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
        for f, side in enumerate(markers):  # right, left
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


@dataclass
class QualityThresholds:
    """Per-clip limits above which a retargeted clip is flagged and left out of training sets.
    The tendon-jump constants of the source paper are garbled; these are BioMimic's choices."""

    joint_limit_tolerance: float = 0.01
    """rad (or m) beyond a joint's range that counts as a violation."""
    max_joint_limit_violation_rate: float = 0.0
    tendon_ema_alpha: float = 0.1
    """Smoothing of the running tendon-length baseline."""
    tendon_jump_ratio: float = 5.0
    """A frame's relative length change is a jump when it exceeds this many times its running mean ..."""
    tendon_jump_min_rate: float = 5.0
    """... and this many tendon lengths per second (so still tendons do not trigger on noise)."""
    max_tendon_jump_rate: float = 0.01
    max_site_rmse_m: float = 0.05
    max_penetration_m: float = 0.02
    max_self_penetration_m: float = 0.02
    """Beyond what the model's parts overlap in its default pose: no simulated body reaches a
    pose with an arm inside its trunk, so tracking it fails by that much."""
    max_floating_m: float = 0.10
    stance_band_m: float = 0.02
    """A foot whose lowest point is this close to the floor, and no higher than the other, is in
    stance for the skate measure."""
    max_foot_skate_m_s: float = 0.1
    max_joint_velocity_rad_s: float = 30.0
    max_pelvis_tilt_deg: float = 30.0
    """Median forward (or backward) tilt of the pelvis from standing beyond which a clip is
    flagged: walking keeps it within about 10 degrees; beyond 30 is a hunched or seated subject,
    or pelvis markers the calibration read as a tilt."""
    min_upright: float = 0.5
    """Median cosine of the ankles-to-pelvis line with the vertical below which a clip is flagged:
    a body lying down for most of a clip is more often a source read with the wrong up axis."""


@dataclass
class RetargetQuality:
    frames: int
    joint_limit_violation_rate: float  # fraction of frames with an independent joint outside its range
    tendon_jump_rate: float  # fraction of (frame, tendon) pairs flagged as jumps
    site_rmse_m: float  # the sites against their targets, the ground fix's vertical shift left out
    max_penetration_m: float
    max_floating_m: float  # highest the lower foot is above the floor, flight phases left out
    foot_skate_m_s: float  # median horizontal speed of a foot in stance (its slowest sole point)
    max_joint_velocity_rad_s: float
    upright: float = 1.0  # median cosine of the ankles-to-pelvis line with the vertical (targets)
    ground_shift_m: float = 0.0  # mean |vertical offset| of the sites from their targets: the ground fix's move
    foot_skate_samples: int = 0  # (frame, foot) samples in stance the skate is the median of
    flight_frames: int = 0  # frames of ballistic flight (running, jumping), where floating is right
    pelvis_tilt_deg: float = 0.0  # median forward tilt of the pelvis from its standing orientation
    hip_flexion_deg: tuple[float, float] = (0.0, 0.0)  # 5th and 95th percentiles over both hips and the clip
    max_self_penetration_m: float = 0.0  # deepest one body part goes into another (an arm into the trunk)
    flagged: bool = False
    reasons: tuple[str, ...] = ()

    def as_dict(self) -> dict:
        d = asdict(self)
        d["reasons"] = list(self.reasons)
        return d


def foot_skate(
    model: mujoco.MjModel, qpos: np.ndarray, fps: float, forward_axis, stance_band: float
) -> tuple[float, int]:
    """Median horizontal speed (m/s) of a foot in stance, and how many (frame, foot) samples that
    is. A foot is in stance while its lowest point is within `stance_band` of the floor and no
    higher than the other foot (plus 5 mm): a band, not a razor-thin contact test, so a sole that
    hovers a few millimetres up still counts (on some models it always does). Its speed is that of
    its slowest heel/toe point: zero for a planted foot rolling over heel or toe."""
    markers = sole_markers(model, forward_axis)
    data = mujoco.MjData(model)
    count = len(markers["right"])
    pts = np.empty((qpos.shape[0], 2, count, 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for f, side in enumerate(markers):  # right, left
            for k, (b, local) in enumerate(markers[side]):
                pts[t, f, k] = data.xpos[b] + data.xmat[b].reshape(3, 3) @ local
    speed = (np.linalg.norm(np.diff(pts[..., :2], axis=0), axis=-1) * fps).min(axis=-1)  # (T-1, 2)
    low = foot_heights(model, qpos)
    stance = (low < stance_band) & (low <= low[:, ::-1] + 0.005)
    stance = stance[1:] & stance[:-1]
    samples = int(stance.sum())
    return (float(np.median(speed[stance])) if samples else 0.0), samples


def airborne_flight(root_height: np.ndarray, lower_foot: np.ndarray, fps: float, clearance: float) -> np.ndarray:
    """(T,) frames of ballistic flight: both feet above `clearance` while the root falls with an
    acceleration near gravity's (a parabola fitted over the span and a frame either side, between
    0.4 g and 2 g downwards, that fits: a step up and down is not a flight). A run's or a jump's
    flight phase, where a foot off the floor is right; a body hovering or sinking steadily is not
    ballistic."""
    flight = np.zeros(len(root_height), dtype=bool)
    for a, b in true_runs(lower_foot > clearance):
        lo, hi = max(0, a - 1), min(len(root_height), b + 1)
        if hi - lo < 3:
            continue
        t = np.arange(lo, hi) / fps
        z = root_height[lo:hi]
        fit = np.polyfit(t, z, 2)
        residual = np.sqrt(np.mean((np.polyval(fit, t) - z) ** 2))
        if -2.0 * GRAVITY <= 2.0 * fit[0] <= -0.4 * GRAVITY and residual <= max(0.01, 0.15 * np.ptp(z)):
            flight[a:b] = True
    return flight


def joint_limit_violation_rate(model: mujoco.MjModel, qpos: np.ndarray, tolerance: float) -> float:
    """Fraction of frames where an independent limited joint is outside its range (coupled joints
    follow their couplings, whose declared ranges the models do not keep)."""
    joints = [j for j in independent_joints(model) if model.jnt_limited[j] and int(model.jnt_type[j]) in SCALAR_JOINTS]
    if not joints:
        return 0.0
    q = qpos[:, model.jnt_qposadr[joints]]
    lo, hi = model.jnt_range[joints, 0], model.jnt_range[joints, 1]
    return float(((q < lo - tolerance) | (q > hi + tolerance)).any(axis=1).mean())


def tendon_lengths(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    out = np.empty((qpos.shape[0], model.ntendon))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        out[t] = data.ten_length
    return out


def tendon_jump_rate(lengths: np.ndarray, fps: float, th: QualityThresholds) -> float:
    """Fraction of (frame, tendon) pairs whose relative length change jumps above its exponential
    moving average: a muscle path snapping across a wrapping surface, or a posture flip."""
    if lengths.shape[1] == 0 or lengths.shape[0] < 2:
        return 0.0
    rel = np.abs(np.diff(lengths, axis=0)) / np.maximum(np.abs(lengths[:-1]), 1e-6)
    ema = rel[0].copy()
    jumps = np.zeros_like(rel, dtype=bool)
    for t in range(rel.shape[0]):
        jumps[t] = (rel[t] > th.tendon_jump_ratio * ema) & (rel[t] * fps > th.tendon_jump_min_rate)
        ema = th.tendon_ema_alpha * rel[t] + (1 - th.tendon_ema_alpha) * ema
    return float(jumps.mean())


def retarget_quality(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    fps: float,
    site_pos: np.ndarray,
    targets,
    site_names: list[str],
    thresholds: QualityThresholds | None = None,
    has_feet: bool = True,
    forward_axis=(0.0, -1.0, 0.0),
    qvel: np.ndarray | None = None,
    self_pairs: list[tuple[int, int, float]] | None = None,
) -> RetargetQuality:
    """The per-clip report: `site_pos` (T, S, 3) are the body's mimic sites, `targets` the
    MarkerSet (named by mimic site) the IK tracked; `self_pairs` the model's
    `self_collision_pairs` when the caller has them (a retargeter reuses them clip after clip)."""
    th = thresholds or QualityThresholds()
    idx = [site_names.index(n) for n in targets.names]
    error = site_pos[:, idx] - targets.positions
    # The ground fix moves the root, so every site, up or down by the same amount in a frame: that
    # shift is reported on its own, not as tracking error.
    shift = error[..., 2].mean(axis=1)
    error[..., 2] -= shift[:, None]
    rmse = float(np.sqrt(np.mean(np.sum(error**2, axis=-1))))
    penetration = floating = skate = 0.0
    skate_samples, flight = 0, np.zeros(len(qpos), dtype=bool)
    if has_feet:
        heights = foot_heights(model, qpos)
        penetration = float(max(0.0, -heights.min()))
        lower = heights.min(axis=1)
        flight = airborne_flight(qpos[:, 2], lower, fps, th.stance_band_m)
        floating = float(max(0.0, lower[~flight].max(initial=0.0)))
        skate, skate_samples = foot_skate(model, qpos, fps, forward_axis, th.stance_band_m)
    hinges = [j for j in independent_joints(model) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    qvel = finite_difference_qvel(model, qpos, fps) if qvel is None else qvel
    q = RetargetQuality(
        frames=int(qpos.shape[0]),
        joint_limit_violation_rate=joint_limit_violation_rate(model, qpos, th.joint_limit_tolerance),
        tendon_jump_rate=tendon_jump_rate(tendon_lengths(model, qpos), fps, th),
        site_rmse_m=rmse,
        max_penetration_m=penetration,
        max_floating_m=floating,
        foot_skate_m_s=skate,
        max_joint_velocity_rad_s=float(np.abs(qvel[:, model.jnt_dofadr[hinges]]).max()) if hinges else 0.0,
        ground_shift_m=float(np.abs(shift).mean()),
        foot_skate_samples=skate_samples,
        flight_frames=int(flight.sum()),
        max_self_penetration_m=deepest_self_penetration(
            model, qpos, self_collision_pairs(model) if self_pairs is None else self_pairs
        ),
    )
    limits = {
        "joint_limit_violation_rate": th.max_joint_limit_violation_rate,
        "tendon_jump_rate": th.max_tendon_jump_rate,
        "site_rmse_m": th.max_site_rmse_m,
        "max_penetration_m": th.max_penetration_m,
        "max_self_penetration_m": th.max_self_penetration_m,
        "max_floating_m": th.max_floating_m,
        "foot_skate_m_s": th.max_foot_skate_m_s,
        "max_joint_velocity_rad_s": th.max_joint_velocity_rad_s,
    }
    q.upright = upright(targets)
    tilt, hips = pelvis_tilt(model, qpos, forward_axis), hip_flexion(model, qpos, forward_axis)
    q.pelvis_tilt_deg = float(np.median(tilt)) if tilt.size else 0.0
    if hips.size:
        q.hip_flexion_deg = tuple(float(v) for v in np.percentile(hips, [5, 95]))
    q.reasons = tuple(f"{k} {getattr(q, k):.4g} > {v:g}" for k, v in limits.items() if getattr(q, k) > v)
    if abs(q.pelvis_tilt_deg) > th.max_pelvis_tilt_deg:
        q.reasons += (
            f"pelvis_tilt_deg {q.pelvis_tilt_deg:.1f} beyond +-{th.max_pelvis_tilt_deg:g} (a hunched or seated "
            "subject, or pelvis markers off the body's sites: calibrate on a static trial, --source.static-trial)",
        )
    if q.upright < th.min_upright:
        q.reasons += (f"upright {q.upright:.2f} < {th.min_upright:g} (lying down, or is --source.up-axis wrong?)",)
    q.flagged = bool(q.reasons)
    return q


def upright(targets) -> float:
    """Median over frames of the cosine between the vertical and the line from the ankles' midpoint
    to the pelvis (1: standing; near 0: lying); 1 when the targets lack those sites."""
    names = targets.names
    ankles = [names.index(n) for n in ("mimic_ankle_r", "mimic_ankle_l") if n in names]
    if "mimic_pelvis" not in names or not ankles:
        return 1.0
    line = targets.positions[:, names.index("mimic_pelvis")] - targets.positions[:, ankles].mean(axis=1)
    cos = line[:, 2] / np.maximum(np.linalg.norm(line, axis=1), 1e-9)
    return float(np.median(cos))


def pelvis_tilt(model: mujoco.MjModel, qpos: np.ndarray, forward_axis) -> np.ndarray:
    """(T,) forward tilt (degrees; backward negative) of the free root body from its orientation
    at qpos0 (the standing pose), measured in the subject's own heading; empty without a free root."""
    if model.njnt == 0 or model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        return np.zeros(0)
    adr = int(model.jnt_qposadr[0])
    fwd = np.asarray(forward_axis, dtype=np.float64)
    rel = np.empty((qpos.shape[0], 4))
    inverse0 = np.empty(4)
    mujoco.mju_negQuat(inverse0, model.qpos0[adr + 3 : adr + 7])
    for t, quat in enumerate(qpos[:, adr + 3 : adr + 7]):
        mujoco.mju_mulQuat(rel[t], quat, inverse0)
    up, ahead = np.empty((len(rel), 3)), np.empty((len(rel), 3))
    for t, quat in enumerate(rel):
        mujoco.mju_rotVecQuat(up[t], np.array([0.0, 0.0, 1.0]), quat)
        mujoco.mju_rotVecQuat(ahead[t], fwd, quat)
    heading = ahead * [1.0, 1.0, 0.0]
    heading /= np.maximum(np.linalg.norm(heading, axis=1, keepdims=True), 1e-9)
    return np.degrees(np.arctan2(np.sum(up * heading, axis=1), up[:, 2]))


def hip_flexion(model: mujoco.MjModel, qpos: np.ndarray, forward_axis) -> np.ndarray:
    """(T, H) hip flexion in degrees (thigh forward positive) of each hip hinge turning about the
    body's lateral axis at qpos0, whatever the model names or signs it."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    fwd = np.asarray(forward_axis, dtype=np.float64)
    lateral = np.cross([0.0, 0.0, 1.0], fwd)
    columns, signs = [], []
    for j in range(model.njnt):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or "hip" not in model.joint(j).name.lower():
            continue
        axis = data.xaxis[j]
        if abs(axis @ lateral) > 0.9:
            columns.append(int(model.jnt_qposadr[j]))
            signs.append(np.sign(np.cross(axis, [0.0, 0.0, -1.0]) @ fwd))
    return np.degrees(qpos[:, columns] * np.array(signs)) if columns else np.zeros((qpos.shape[0], 0))
