"""A healthy level-walking reference built from a measured gait cycle, made consistent with a body.

Source: `sample_gait_cycle.csv` from MyoSuite 3.0.0 (Apache-2.0, see `data/NOTICE.md`): one
measured gait cycle of a healthy subject (hip flexion/adduction/rotation, knee, ankle for both
legs, pelvis orientation and velocity, feet relative to the pelvis), 247 samples.

Joint angles are fitted by a truncated Fourier series (the cycle is periodic; this gives smooth,
exactly periodic angles and lets us sample at any rate). The root is *not* taken from the
table: inverse kinematics (`stance_ik`) places the body so that stance feet rest on the floor
without sliding and swinging feet clear it, which is what "kinematically consistent" means for a
different skeleton than the subject's. Time comes last: the cycle is timed to a target speed.
"""

from __future__ import annotations

from importlib.resources import files

import mujoco
import numpy as np

from biomimic.bodies import load_body
from biomimic.errors import ConfigError
from biomimic.motion.kinematics import apply_joint_equalities, site_positions
from biomimic.motion.motion import Motion
from biomimic.motion.quality import contact_quality, foot_heights
from biomimic.motion.stance_ik import IK_VARIANTS, ik_model, solve_stance_ik

SOURCE = {
    "dataset": "MyoSuite sample_gait_cycle.csv (measured healthy level-walking cycle)",
    "package": "myosuite==3.0.0 (PyPI), myosuite/envs/myo/assets/leg/sample_gait_cycle.csv",
    "license": "Apache-2.0",
    "citation": "Vittorio Caggiano, Huawei Wang, Guillaume Durandau, Massimo Sartori, Vikash Kumar. "
    "MyoSuite: A contact-rich simulation suite for musculoskeletal motor control. L4DC 2022.",
}

# Model joint -> table column. The table follows OpenSim conventions (knee flexion positive).
JOINT_COLUMNS = {
    "hip_flexion_r": "hip_flexion_r",
    "hip_adduction_r": "hip_adduction_r",
    "hip_rotation_r": "hip_rotation_r",
    "knee_angle_r": "osl_knee_angle_r",
    "ankle_angle_r": "osl_ankle_angle_r",
    "hip_flexion_l": "hip_flexion_l",
    "hip_adduction_l": "hip_adduction_l",
    "hip_rotation_l": "hip_rotation_l",
    "knee_angle_l": "knee_angle_l",
    "ankle_angle_l": "ankle_angle_l",
}


def load_gait_table() -> dict[str, np.ndarray]:
    path = files("biomimic.motion.data") / "sample_gait_cycle.csv"
    with path.open() as f:
        table = np.genfromtxt(f, delimiter=",", names=True)
    return {name: np.asarray(table[name], dtype=np.float64) for name in table.dtype.names}


def stance_labels(table: dict[str, np.ndarray], phase: np.ndarray, harmonics: int) -> np.ndarray:
    """(n, 2: right, left) stance flags at `phase` from the source's own gait events: a foot is
    in stance while it moves backward relative to the pelvis."""
    labels = []
    for side in ("r", "l"):
        fit = PeriodicFit(table[f"{side}_foot_relative_X"], harmonics)
        eps = 1e-4
        labels.append(fit(phase + eps) - fit(phase - eps) < 0)
    return np.stack(labels, axis=1)


def estimate_sample_rate(table: dict[str, np.ndarray]) -> float:
    """The table gives no sample rate. A stance foot is still on the ground, so relative to the
    pelvis it moves back at the pelvis speed: rate = speed / (per-sample foot displacement)."""
    rates = []
    for side in ("l", "r"):
        height = table[f"{side}_foot_relative_Z"]
        dx = np.diff(table[f"{side}_foot_relative_X"])
        stance = height[:-1] < np.percentile(height, 40)
        rates.append(np.median(-table["pelvis_vel_X"][:-1][stance] / dx[stance]))
    return float(np.mean(rates))


class PeriodicFit:
    """Truncated Fourier series of one period of samples, after removing end-to-end drift."""

    def __init__(self, samples: np.ndarray, harmonics: int):
        n = len(samples)
        drift = (2 * samples[-1] - samples[-2]) - samples[0]
        detrended = samples - drift * np.arange(n) / n
        coeffs = np.fft.rfft(detrended) / n
        self.coeffs = coeffs[: harmonics + 1]

    def __call__(self, phase: np.ndarray) -> np.ndarray:
        k = np.arange(len(self.coeffs))
        terms = self.coeffs[None, :] * np.exp(2j * np.pi * k[None, :] * np.asarray(phase)[:, None])
        return terms[:, 0].real + 2 * terms[:, 1:].real.sum(axis=1)


# Why velocities are smoothed: frame by frame, the stance IK's pose stepped by up to a few
# centimetres where a pin was set or released, and differenced as they were, those steps gave
# velocity spikes of 1.7 m/s (pelvis) and 11 rad/s (joints), the state an episode starting on such
# a frame was thrown into. The whole-trajectory pass (`SMOOTHNESS`) removes the steps; the light
# smoothing stays as a guard for walks built with `smoothness=0`.
VELOCITY_SMOOTHING_S = 0.015

# Weight of each coordinate's squared second difference (per 200 Hz frame, m or rad) in the
# IK's whole-trajectory pass (`stance_ik.refine_trajectory`), against 1 per rad^2 of joint angle
# off the data and 1e5 per m^2 of a pinned point off its anchor. Chosen on legs22 from 1e2-1e5
# (docs/motion.md, "The whole trajectory at once"): from 1e4 the ground force the centre of mass implies
# never drops under half body weight and lands once per stance; larger costs ankle correlation.
SMOOTHNESS = 1e4
# The centre-of-mass term and the mid-swing lift per body (`build_walk`'s defaults, so that
# `biomimic build-walk` rebuilds the bundled files): on for legs22 since 2026-12-24 (its implied
# ground force double-peaked, 1.0-1.3 BW, trough 0.76; the shipped walk-level and walk-rough track
# that walk); off for myolegs (and so myofullbody), where the term's walk puts one foot through
# the other in mid-swing (docs/motion.md, "The centre of mass's path").
COM_OPTIONS: dict[str, tuple[float, float]] = {"legs22": (1.0, 0.02)}


def smooth_periodic(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing (sigma in samples) along axis 0 of a sequence that repeats."""
    radius = int(3 * sigma)
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.concatenate([x[-radius:], x, x[:radius]]) if radius else x
    return np.stack([np.convolve(padded[:, c], kernel, mode="valid") for c in range(x.shape[1])], axis=1)


def _quat(axis: int, angle: np.ndarray) -> np.ndarray:
    q = np.zeros((len(angle), 4))
    q[:, 0] = np.cos(angle / 2)
    q[:, 1 + axis] = np.sin(angle / 2)
    return q


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty_like(a)
    for i in range(len(a)):
        mujoco.mju_mulQuat(out[i], a[i], b[i])
    return out


def _cycle_poses(model: mujoco.MjModel, body, table, phase: np.ndarray, harmonics: int) -> np.ndarray:
    """Poses over one cycle with the root at the origin, facing +x."""
    n = len(phase)
    qpos = np.tile(model.qpos0, (n, 1))
    for joint, column in JOINT_COLUMNS.items():
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        if jid < 0:
            continue  # e.g. hip rotation is locked in legs22
        angle = body.info.opensim_signs.get(joint, 1.0) * PeriodicFit(table[column], harmonics)(phase)
        lo, hi = model.jnt_range[jid]
        qpos[:, model.jnt_qposadr[jid]] = np.clip(angle, lo, hi) if model.jnt_limited[jid] else angle
    apply_joint_equalities(model, qpos)
    fwd = body.info.forward_axis
    heading = -np.arctan2(fwd[1], fwd[0])
    yaw = PeriodicFit(table["pelvis_euler_yaw"], harmonics)(phase)
    yaw = yaw - yaw.mean() + heading
    pitch = PeriodicFit(table["pelvis_euler_pitch"], harmonics)(phase)
    roll = PeriodicFit(table["pelvis_euler_roll"], harmonics)(phase)
    zero = np.zeros(n)
    tilt = _quat_mul(_quat(2, yaw - heading), _quat_mul(_quat(1, pitch), _quat(0, roll)))
    qpos[:, 3:7] = _quat_mul(tilt, _quat(2, zero + heading))
    qpos[:, :3] = 0.0
    return qpos


def build_walk(
    body_name: str = "legs22",
    duration: float = 6.0,
    fps: float = 200.0,
    harmonics: int = 12,
    speed: float | None = 1.25,
    smoothness: float = SMOOTHNESS,
    com_weight: float | None = None,
    swing_lift: float | None = None,
) -> Motion:
    """Level walking for `body_name`, at least `duration` seconds of whole cycles at `fps`.

    The IK is geometric (per gait phase); time comes last. With `speed` set, the cycle lasts
    stride / speed, so a body with shorter legs than the subject's walks at the subject's speed
    with a higher cadence (as people do); with `speed=None` it keeps the source's cycle time.
    `smoothness` weighs every coordinate's second difference in the IK's whole-trajectory pass
    (0: frame by frame only, as the walks bundled before 2026-12-23).
    `com_weight` weighs the centre of mass's squared acceleration (in g) in the same pass, and
    `swing_lift` raises a swinging foot's clearance at mid-swing (m); None: the body's entry in
    `COM_OPTIONS` (else 0, off).
    """
    body = load_body(body_name)
    model = body.model
    if not body.free_root:
        raise ConfigError(f"body {body_name!r} has no free root; walking needs one")
    if not smoothness >= 0:
        raise ConfigError(f"smoothness must be >= 0 (0: frame by frame only), got {smoothness}")
    default_weight, default_lift = COM_OPTIONS.get(body_name, (0.0, 0.0))
    com_weight = default_weight if com_weight is None else com_weight
    swing_lift = default_lift if swing_lift is None else swing_lift
    for name, value in (("com_weight", com_weight), ("swing_lift", swing_lift)):
        if not value >= 0:
            raise ConfigError(f"{name} must be >= 0 (0: off), got {value}")
    table = load_gait_table()
    source_rate = estimate_sample_rate(table)
    n_source = len(table["pelvis_vel_X"])
    frames_per_cycle = int(round(n_source / source_rate * fps))

    # Four cycles of data poses: the IK settles into a periodic gait within two, the third is kept.
    phase = np.arange(4 * frames_per_cycle + 1) / frames_per_cycle
    targets = _cycle_poses(model, body, table, phase, harmonics)
    targets[:, 2] = -foot_heights(model, targets[:1]).min()  # start standing on the floor
    model_with_markers, sites = ik_model(body)
    stance_ik = stance_labels(table, phase, harmonics)
    kept = slice(2 * frames_per_cycle, 3 * frames_per_cycle)
    candidates = []
    for variant in IK_VARIANTS:
        solved = solve_stance_ik(
            model_with_markers, sites, targets, stance_ik, variant, smoothness, com_weight, fps, swing_lift
        )
        q = contact_quality(model, solved[kept], body.info.forward_axis, stance=stance_ik[kept])
        score = max(q.max_penetration_m / 0.01, q.max_stance_float_m / 0.01, q.max_stance_slide_m / 0.02)
        candidates.append((score, variant, solved))
    score, variant, solved = min(candidates, key=lambda c: c[0])
    cycle = solved[kept].copy()
    stride = solved[3 * frames_per_cycle, :3] - solved[2 * frames_per_cycle, :3]
    # Straighten the path: remove what lateral drift is left over a cycle.
    cycle[:, 1] -= np.arange(frames_per_cycle) / frames_per_cycle * stride[1]
    cycle[:, :2] -= cycle[0, :2]
    closure = float(np.abs(solved[3 * frames_per_cycle, 2:] - solved[2 * frames_per_cycle, 2:]).max())
    source_period = frames_per_cycle / fps
    period = stride[0] / speed if speed else source_period
    one_cycle = Motion(
        fps=frames_per_cycle / period,
        qpos=cycle,
        qvel=np.zeros((len(cycle), model.nv)),
        joint_names=body.joint_names,
        body=body_name,
        loop_offset=np.array([stride[0], 0.0, 0.0]),
    )
    cycle = one_cycle.resample(fps, model).qpos
    frames_per_cycle = cycle.shape[0]
    period = frames_per_cycle / fps

    n_cycles = int(np.ceil(duration / period))
    offset = np.array([stride[0], 0.0, 0.0])
    frames = np.concatenate([cycle + np.pad(offset * c, (0, model.nq - 3))[None] for c in range(n_cycles)])
    # Central differences on the configuration manifold, wrapping around the cycle.
    wrap = np.concatenate(
        [
            frames[-1:] - np.pad(offset * n_cycles, (0, model.nq - 3)),
            frames,
            frames[:1] + np.pad(offset * n_cycles, (0, model.nq - 3)),
        ]
    )
    qvel = np.empty((frames.shape[0], model.nv))
    for t in range(frames.shape[0]):
        mujoco.mj_differentiatePos(model, qvel[t], 2.0 / fps, wrap[t], wrap[t + 2])
    qvel = smooth_periodic(qvel, VELOCITY_SMOOTHING_S * fps)

    cycle_phase = (np.arange(frames.shape[0]) % frames_per_cycle) / frames_per_cycle
    stance = stance_labels(table, cycle_phase, harmonics)
    quality = contact_quality(model, frames, body.info.forward_axis, stance=stance)
    speed = stride[0] / period
    metadata = {
        "name": "level_walk",
        "source": SOURCE,
        "source_sample_rate_hz_estimated": round(source_rate, 2),
        "fourier_harmonics": harmonics,
        "cycle_period_s": period,
        "source_cycle_period_s": source_period,
        "stride_length_m": float(stride[0]),
        "speed_m_s": float(speed),
        "cadence_steps_per_min": float(120.0 / period),
        "lateral_drift_removed_m": float(stride[1]),
        "cycles": n_cycles,
        "contact_quality": quality.as_dict(),
        "cycle_closure_error": closure,
        "ik_variant": {"toe_points": variant.toe_points, "floor_when_pinned": variant.floor_when_pinned},
        "ik_variant_scores": [round(c[0], 3) for c in candidates],
        "ik_smoothness": smoothness,
        "ik_com_weight": com_weight,
        "ik_swing_lift_m": swing_lift,
        "notes": "joint angles fitted to the data, then Gauss-Newton IK keeps stance heel/toe "
        "points fixed on the floor (heel, then both, then toe), feet above the floor, joint couplings "
        "exact, then all frames solved together with every coordinate's acceleration penalized (no "
        "jumps where the pins change)"
        + (", and the centre of mass's acceleration (a ground force in human ranges)" if com_weight else "")
        + (", a swinging foot lifted at mid-swing" if swing_lift else "")
        + "; pelvis yaw relative to its cycle mean",
    }
    return Motion(
        fps=fps,
        qpos=frames,
        qvel=qvel,
        joint_names=body.joint_names,
        body=body_name,
        site_names=[n for n, _ in body.info.mimic_sites],
        site_pos=site_positions(model, frames, body.mimic_site_ids),
        loop_offset=offset * n_cycles,
        metadata=metadata,
        stance=stance,
    )
