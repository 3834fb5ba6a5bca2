"""A healthy level-walking reference built from a measured gait cycle, made consistent with a body.

Source: `sample_gait_cycle.csv` from MyoSuite 3.0.0 (Apache-2.0, see `data/NOTICE.md`): one
measured gait cycle of a healthy subject (hip flexion/adduction/rotation, knee, ankle for both
legs, pelvis orientation and velocity, feet relative to the pelvis), 247 samples.

Joint angles are fitted by a truncated Fourier series (the cycle is periodic; this gives smooth,
exactly periodic angles and lets us sample at any rate). The root is *not* taken from the
table: it is solved from the body's own kinematics so that the lowest foot point touches the
floor and the foot in contact does not slide (it rolls about its contact point), which is what
"kinematically consistent" means for a different skeleton than the subject's.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib.resources import files

import mujoco
import numpy as np

from biomimic.bodies import build_spec, load_body
from biomimic.motion.kinematics import apply_joint_equalities, collision_geoms, site_positions, sole_samples
from biomimic.motion.motion import Motion
from biomimic.motion.quality import FOOT_BODIES, contact_quality, sole_markers, track_feet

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


def _ik_model(body) -> tuple[mujoco.MjModel, dict[str, tuple[str, ...]]]:
    """The body's scene with heel and toe marker sites on each sole, for the contact tasks."""
    spec = build_spec(body.name)
    sites = {}
    for side, markers in sole_markers(body.model, body.info.forward_axis).items():
        names = []
        for label, (b, local) in zip(("heel", "toe", "toe2"), markers, strict=True):
            name = f"ik_{label}_{side[0]}"
            spec.body(body.model.body(b).name).add_site(name=name, pos=local.tolist(), size=[0.005, 0, 0])
            names.append(name)
        sites[side[0]] = tuple(names)
    return spec.compile(), sites


# Rocker phases as fractions of stance: the heel carries from heel strike to heel rise, the toe
# from foot flat to toe off (Perry's heel, ankle and forefoot rockers).
HEEL_CONTACT = (0.0, 0.6)
TOE_CONTACT = (0.12, 1.0)


def _coupling_matrix(model: mujoco.MjModel, qpos: np.ndarray, free: list[int]) -> np.ndarray:
    """d(qvel)/d(free dofs): coupled joints move with their driver (derivative of the polynomial)."""
    C = np.zeros((model.nv, len(free)))
    column = {dof: i for i, dof in enumerate(free)}
    for dof, i in column.items():
        C[dof, i] = 1.0
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or model.eq_obj2id[e] < 0:
            continue
        y, x = model.eq_obj1id[e], model.eq_obj2id[e]
        dx = qpos[model.jnt_qposadr[x]] - model.qpos0[model.jnt_qposadr[x]]
        a = model.eq_data[e, :5]
        slope = a[1] + 2 * a[2] * dx + 3 * a[3] * dx**2 + 4 * a[4] * dx**3
        C[model.jnt_dofadr[y], column[model.jnt_dofadr[x]]] = slope
    return C


class _StanceIK:
    """Gauss-Newton IK over the body's independent coordinates, couplings kept exact.

    Written here rather than with mink because walking needs two things mink's limits do not
    give: feet that are pushed back out of the floor (its collision limit only stops deeper
    penetration) and coupled knee joints that stay exactly on their constraint.
    """

    def __init__(self, model: mujoco.MjModel, sites: dict, feet: list[np.ndarray], floor_when_pinned: bool):
        from biomimic.bodies.registry import independent_joints

        self.model, self.data = model, mujoco.MjData(model)
        self.free = [
            d
            for j in independent_joints(model)
            for d in range(model.jnt_dofadr[j], model.jnt_dofadr[j] + (6 if model.jnt_type[j] == 0 else 1))
        ]
        self.hinge_q = np.array([model.jnt_qposadr[j] for j in independent_joints(model) if model.jnt_type[j] != 0])
        self.hinge_col = np.array(
            [self.free.index(model.jnt_dofadr[j]) for j in independent_joints(model) if model.jnt_type[j] != 0]
        )
        self.sites = sites
        self.feet = feet
        self.floor_when_pinned = floor_when_pinned
        self.jacp = np.zeros((3, model.nv))

    def _point_jacobian(self, point: np.ndarray, body: int) -> np.ndarray:
        mujoco.mj_jac(self.model, self.data, self.jacp, None, point, body)
        return self.jacp.copy()

    def solve(
        self,
        q: np.ndarray,
        target: np.ndarray,
        anchors: dict[str, np.ndarray],
        iterations: int = 6,
        w_posture: float = 1.0,
        w_root: float = 10.0,
        w_contact: float = 1e5,
        w_floor: float = 1e4,
        clearance: float = 0.004,
    ) -> np.ndarray:
        m, d = self.model, self.data
        q = q.copy()
        lifted: set[int] = set()  # floor rows stay on once used: switching them off makes GN chatter
        for _ in range(iterations):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            C = _coupling_matrix(m, q, self.free)
            rows, res = [], []
            # Posture of the anatomical joints.
            J = np.zeros((len(self.hinge_q), len(self.free)))
            J[np.arange(len(self.hinge_q)), self.hinge_col] = 1.0
            rows.append(np.sqrt(w_posture) * J)
            res.append(np.sqrt(w_posture) * (q[self.hinge_q] - target[self.hinge_q]))
            # Root orientation (local-frame error) and lateral position.
            err = np.zeros(3)
            mujoco.mju_subQuat(err, q[3:7], target[3:7])
            J = np.zeros((4, len(self.free)))
            J[:3, 3:6] = np.eye(3)
            J[3, 1] = 1.0
            rows.append(np.sqrt(w_root) * J)
            res.append(np.sqrt(w_root) * np.append(err, q[1] - target[1]))
            # Stance contact points pinned to their anchors.
            for name, anchor in anchors.items():
                sid = m.site(name).id
                Jp = self._point_jacobian(d.site_xpos[sid], m.site_bodyid[sid]) @ C
                rows.append(np.sqrt(w_contact) * Jp)
                res.append(np.sqrt(w_contact) * (d.site_xpos[sid] - anchor))
            # No foot goes through the floor: a penalty that starts `clearance` above it for a
            # swinging foot (so Gauss-Newton settles above zero instead of chattering across it)
            # and at the floor itself for a foot in contact (its pinned markers lie on it).
            for side, geoms in zip(("r", "l"), self.feet, strict=True):
                pinned = any(name in anchors for name in self.sites[side])
                if pinned and not self.floor_when_pinned:
                    continue
                level = 0.0 if pinned else clearance
                for g in geoms:
                    pts = sole_samples(m, d, g)
                    low = pts[int(np.argmin(pts[:, 2]))]
                    if low[2] < level or g in lifted:
                        lifted.add(g)
                        Jz = (self._point_jacobian(low, int(m.geom_bodyid[g])) @ C)[2:3]
                        rows.append(np.sqrt(w_floor) * Jz)
                        res.append(np.sqrt(w_floor) * (low[2:3] - level))
            A, r = np.vstack(rows), np.concatenate(res)
            step = -np.linalg.solve(A.T @ A + 1e-4 * np.eye(A.shape[1]), A.T @ r)
            mujoco.mj_integratePos(m, q, C @ step, 1.0)
            for j in range(m.njnt):
                if m.jnt_limited[j] and m.jnt_type[j] in (2, 3):
                    a = m.jnt_qposadr[j]
                    q[a] = np.clip(q[a], *m.jnt_range[j])
            apply_joint_equalities(m, q)
        return q


def _stance_fraction(stance: np.ndarray) -> np.ndarray:
    n = stance.shape[0]
    frac = np.zeros(stance.shape)
    for f in range(stance.shape[1]):
        starts = np.flatnonzero(stance[:, f] & ~np.roll(stance[:, f], 1))
        stops = np.flatnonzero(stance[:, f] & ~np.roll(stance[:, f], -1))
        for a in starts:
            later = stops[stops >= a]
            b = later[0] if len(later) else n - 1
            frac[a : b + 1, f] = np.linspace(0.0, 1.0, b - a + 1)
    return frac


@dataclass(frozen=True)
class IKVariant:
    """How stance is pinned. Mesh feet (legs22) do best on one toe point with the floor term off
    for the pinned foot; ellipsoid soles (myolegs) need two toe points, or a foot on its toes
    turns about that one point, and the floor term, or their curved sole sinks in."""

    toe_points: int
    floor_when_pinned: bool


IK_VARIANTS = (IKVariant(toe_points=1, floor_when_pinned=False), IKVariant(toe_points=2, floor_when_pinned=True))


def _solve_ik(
    model: mujoco.MjModel, sites: dict, targets: np.ndarray, stance: np.ndarray, variant: IKVariant
) -> np.ndarray:
    """Track the data pose while stance heel/toe points stay fixed on the floor and no foot goes
    through it, frame by frame, each frame warm-started from the last."""
    feet = [collision_geoms(model, prefixes) for prefixes in FOOT_BODIES.values()]
    sites = {side: names[: 1 + variant.toe_points] for side, names in sites.items()}
    ik = _StanceIK(model, sites, feet, variant.floor_when_pinned)
    frac = _stance_fraction(stance)
    anchors: dict[str, np.ndarray] = {}
    data = mujoco.MjData(model)
    q = targets[0].copy()
    out = np.empty_like(targets)
    for t in range(targets.shape[0]):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for f, side in enumerate(("r", "l")):
            windows = (HEEL_CONTACT, TOE_CONTACT, TOE_CONTACT)[: len(sites[side])]
            for name, (lo, hi) in zip(sites[side], windows, strict=True):
                low = data.site(name).xpos[2] < 0.01
                if stance[t, f] and frac[t, f] <= hi and (frac[t, f] >= lo or low):
                    if name not in anchors:
                        anchors[name] = np.append(data.site(name).xpos[:2], 0.0)
                else:
                    anchors.pop(name, None)
        q = ik.solve(q, targets[t], anchors)
        out[t] = q
    return out


def build_walk(
    body_name: str = "legs22",
    duration: float = 6.0,
    fps: float = 200.0,
    harmonics: int = 12,
    speed: float | None = 1.25,
) -> Motion:
    """Level walking for `body_name`, at least `duration` seconds of whole cycles at `fps`.

    The IK is geometric (per gait phase); time comes last. With `speed` set, the cycle lasts
    stride / speed, so a body with shorter legs than the subject's walks at the subject's speed
    with a higher cadence (as people do); with `speed=None` it keeps the source's cycle time.
    """
    body = load_body(body_name)
    model = body.model
    if not body.info.free_root:
        raise ValueError(f"body {body_name!r} has no free root; walking needs one")
    table = load_gait_table()
    source_rate = estimate_sample_rate(table)
    n_source = len(table["pelvis_vel_X"])
    frames_per_cycle = int(round(n_source / source_rate * fps))

    # Four cycles of data poses: the IK settles into a periodic gait within two, the third is kept.
    phase = np.arange(4 * frames_per_cycle + 1) / frames_per_cycle
    targets = _cycle_poses(model, body, table, phase, harmonics)
    track, _, _, _ = track_feet(model, targets[:1])
    targets[:, 2] = -track.height.min()
    ik_model, sites = _ik_model(body)
    stance_ik = stance_labels(table, phase, harmonics)
    kept = slice(2 * frames_per_cycle, 3 * frames_per_cycle)
    candidates = []
    for variant in IK_VARIANTS:
        solved = _solve_ik(ik_model, sites, targets, stance_ik, variant)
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
        "notes": "joint angles fitted to the data, then Gauss-Newton IK keeps stance heel/toe "
        "points fixed on the floor (heel, then both, then toe), feet above the floor, joint couplings "
        "exact; pelvis yaw relative to its cycle mean",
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
    )
