"""Joint-angle tables to Motions: OpenSim `.mot`/`.sto` files and plain CSV.

The bodies' joints follow OpenSim coordinate names (`hip_flexion_r`, `knee_angle_r`, ...), so a
table maps onto a body by name, with the body's sign conventions (`BodyInfo.opensim_signs`) and,
for a free-root body, the OpenSim pelvis coordinates mapped onto the root. OpenSim's ground frame
is y up, x forward; BioMimic's world is z up with the body facing its `forward_axis`.
"""

from __future__ import annotations

import csv
import os
import warnings
from pathlib import Path

import mujoco
import numpy as np

from biomimic.bodies.scene import Body
from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.kinematics import SCALAR_JOINTS, JointCouplings, apply_joint_equalities, axis_rotation
from biomimic.motion.motion import Motion

PELVIS_ROTATIONS = ("pelvis_tilt", "pelvis_list", "pelvis_rotation")  # about OpenSim z, x, y, in order
PELVIS_TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
ANGLE_UNITS = ("deg", "rad")
MAX_TABLE_VALUE = 1e5  # degrees, metres or seconds: larger is a damaged file


def opensim_to_world(forward_axis) -> np.ndarray:
    """Rotation taking OpenSim ground axes (x forward, y up, z right) to the world, for a body
    that faces `forward_axis` at qpos0 (z up)."""
    fwd = np.asarray(forward_axis, dtype=np.float64)
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([fwd, up, np.cross(fwd, up)], axis=1)


@guarded_loader
def read_opensim_table(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], bool]:
    """Columns of a `.mot`/`.sto` file and whether its angles are in degrees (`inDegrees`)."""
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such OpenSim file")
    lines = path.read_text(encoding="utf-8-sig", errors="replace").splitlines()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise MotionFormatError(f"{path}: no 'endheader' line; not an OpenSim .mot/.sto file") from None
    header = {}
    for line in lines[:end]:
        if "=" in line:
            key, _, value = line.partition("=")
            header[key.strip().lower()] = value.strip().lower()
    if "indegrees" not in header:
        raise MotionFormatError(f"{path}: header has no 'inDegrees=yes|no' line, so the angle unit is unknown")
    flag = header["indegrees"]
    if flag not in ("yes", "true", "1", "no", "false", "0"):
        raise MotionFormatError(f"{path}: header field inDegrees={flag!r} is neither yes nor no")
    in_degrees = flag in ("yes", "true", "1")
    body = [line for line in lines[end + 1 :] if line.strip()]
    if not body:
        raise MotionFormatError(f"{path}: no column labels after 'endheader'")
    labels = body[0].split("\t") if "\t" in body[0] else body[0].split()
    table = _columns(path, [s.strip() for s in labels], [row.split() for row in body[1:]], first_row=end + 3)
    return _coordinate_values(table), in_degrees


def _coordinate_values(table: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """OpenSim 4 states files label columns by path (`/jointset/hip_r/hip_flexion_r/value`,
    `.../speed`): keep each coordinate's value under its name, drop its speed (the Motion's
    velocities come from the values), and leave other labels as they are."""
    out = {}
    for label, values in table.items():
        parts = label.strip("/").split("/")
        if label.startswith("/jointset/") and len(parts) == 4 and parts[3] in ("value", "speed"):
            if parts[3] == "value":
                out[parts[2]] = values
            continue
        out[label] = values
    return out


@guarded_loader
def read_csv_table(path: str | os.PathLike) -> dict[str, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such CSV file")
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:  # a byte-order mark is not a label
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    except UnicodeDecodeError as exc:
        raise MotionFormatError(f"{path}: not UTF-8 text ({exc}); save the CSV as UTF-8") from exc
    except csv.Error as exc:
        raise MotionFormatError(f"{path}: not a readable CSV file ({exc})") from exc
    if not rows:
        raise MotionFormatError(f"{path}: empty CSV file")
    return _columns(path, [s.strip() for s in rows[0]], rows[1:], first_row=2)


def _columns(path: Path, labels: list[str], rows: list[list[str]], first_row: int) -> dict[str, np.ndarray]:
    if len(set(labels)) != len(labels):
        raise MotionFormatError(f"{path}: duplicate column names {sorted({x for x in labels if labels.count(x) > 1})}")
    if len(rows) < 2:
        raise MotionFormatError(f"{path}: needs at least 2 rows of data, has {len(rows)}")
    data = np.empty((len(rows), len(labels)))
    for r, row in enumerate(rows):
        if len(row) != len(labels):
            raise MotionFormatError(
                f"{path}: line {first_row + r} has {len(row)} values, the header names {len(labels)} columns"
            )
        for c, value in enumerate(row):
            try:
                data[r, c] = float(value)
            except ValueError:
                raise MotionFormatError(
                    f"{path}: line {first_row + r}, column {labels[c]!r}: {value!r} is not a number"
                ) from None
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise MotionFormatError(f"{path}: line {first_row + r}, column {labels[c]!r} is NaN or infinite")
    absurd = np.abs(data) > MAX_TABLE_VALUE
    if absurd.any():
        r, c = np.argwhere(absurd)[0]
        raise MotionFormatError(
            f"{path}: line {first_row + r}, column {labels[c]!r} is {data[r, c]:.3g}, beyond any angle, "
            "position or time a joint-angle table holds"
        )
    return {label: data[:, c] for c, label in enumerate(labels)}


def _frame_rate(table: dict[str, np.ndarray], path: Path, fps: float | None) -> float:
    if "time" in table:
        dt = np.diff(table["time"])
        if np.any(dt <= 0):
            raise MotionFormatError(f"{path}: 'time' must increase, fails at row {int(np.argmax(dt <= 0)) + 1}")
        if np.ptp(dt) > 1e-3 * np.mean(dt) + 1e-9:
            raise MotionFormatError(
                f"{path}: rows are not evenly spaced in time (steps {dt.min():.5f}..{dt.max():.5f} s)"
            )
        rate = float((len(dt)) / (table["time"][-1] - table["time"][0]))
        return float(round(rate)) if abs(rate - round(rate)) < 1e-6 * rate else rate  # times printed rounded
    if fps:
        return float(fps)
    raise MotionFormatError(f"{path}: no 'time' column; pass the frame rate with --source.fps")


def table_to_motion(
    table: dict[str, np.ndarray],
    body: Body,
    in_degrees: bool,
    path: Path,
    fps: float | None = None,
    strict: bool = True,
    source_format: str = "csv",
    knee_flexion: str = "auto",
) -> Motion:
    """Map coordinate columns onto `body`'s joints. Columns the body lacks are an error when
    `strict` (a typo must not vanish); otherwise they are dropped, warned about and recorded.
    `knee_flexion`: the source's sign of knee flexion (`KNEE_FLEXION`)."""
    model = body.model
    rate = _frame_rate(table, path, fps)
    knee_sign, knee_note = knee_flexion_sign(table, in_degrees, knee_flexion, path)
    T = len(next(iter(table.values())))
    qpos = np.tile(model.qpos0, (T, 1))
    signs = body.info.opensim_signs
    used, unknown = [], []
    for group in body.info.opensim_rotations:
        if any(c in table for c in group.columns):
            angles = np.stack([np.asarray(table.get(c, np.zeros(T)), dtype=float) for c in group.columns], axis=1)
            angles = np.deg2rad(angles) if in_degrees else angles
            solve_rotation_group(model, group, angles, qpos, body.info.forward_axis)
            used += [c for c in group.columns if c in table]
    for name, values in table.items():
        if name == "time" or name in used or (body.free_root and name in PELVIS_ROTATIONS + PELVIS_TRANSLATIONS):
            continue
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, body.info.opensim_names.get(name, name))
        if jid < 0 or int(model.jnt_type[jid]) not in SCALAR_JOINTS:
            unknown.append(name)
            continue
        hinge = model.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
        sign = signs.get(name, 1.0) * (knee_sign if name in KNEE_COLUMNS else 1.0)
        qpos[:, model.jnt_qposadr[jid]] = sign * (np.deg2rad(values) if hinge and in_degrees else values)
        used.append(name)
    if body.free_root:
        pelvis = [c for c in PELVIS_ROTATIONS + PELVIS_TRANSLATIONS if c in table]
        W = opensim_to_world(body.info.forward_axis)
        angles = [
            (np.deg2rad(table[c]) if in_degrees else table[c]) if c in table else np.zeros(T) for c in PELVIS_ROTATIONS
        ]
        R = axis_rotation(2, angles[0]) @ axis_rotation(0, angles[1]) @ axis_rotation(1, angles[2])
        world = W @ R @ W.T
        for t in range(T):
            mujoco.mju_mat2Quat(qpos[t, 3:7], world[t].ravel())
        if all(c in table for c in PELVIS_TRANSLATIONS):
            qpos[:, :3] = np.stack([table[c] for c in PELVIS_TRANSLATIONS], axis=1) @ W.T
        used += pelvis
    if not used:
        raise MotionFormatError(
            f"{path}: no column names a joint of body {body.info.name!r} (columns: {', '.join(list(table)[:8])} ...)"
        )
    if unknown:
        msg = f"{path}: columns with no joint in body {body.info.name!r}: {', '.join(unknown)}"
        if strict:
            raise MotionFormatError(msg + " (--source.strict-columns False drops them)")
        warnings.warn(msg + "; dropped", stacklevel=2)
    apply_joint_equalities(model, qpos)
    metadata = {"format": source_format, "source": str(path), "mapped_columns": used, "dropped_columns": unknown}
    if knee_note:
        metadata["conventions"] = {"knee_flexion": knee_note}
    return Motion.from_poses(body, qpos, rate, metadata)


def solve_rotation_group(model: mujoco.MjModel, group, angles: np.ndarray, qpos: np.ndarray, forward_axis) -> None:
    """Set `group.joints` in `qpos` (T, nq) so that `group.child` turns in `group.parent` as the
    OpenSim `angles` (T, 3; rad) turn it. The two models parameterize the rotation differently
    (MyoFullBody's shoulder is a plane of elevation, an elevation and an axial rotation, with the
    shoulder girdle coupled to them), so there is no sign table: each frame is a small
    least-squares solve on the body's own kinematics, warm-started from the frame before."""
    W = opensim_to_world(forward_axis)
    joints = [model.joint(n).id for n in group.joints]
    adr = model.jnt_qposadr[joints]
    lo, hi = model.jnt_range[joints, 0], model.jnt_range[joints, 1]
    parent, child = model.body(group.parent).id, model.body(group.child).id
    couplings = JointCouplings(model)
    data = mujoco.MjData(model)
    pose = model.qpos0.copy()

    def relative(values: np.ndarray) -> np.ndarray:
        pose[adr] = values
        couplings.apply(pose)
        data.qpos[:] = pose
        mujoco.mj_kinematics(model, data)
        return data.xmat[parent].reshape(3, 3).T @ data.xmat[child].reshape(3, 3)

    rest = relative(model.qpos0[adr])
    P0 = data.xmat[parent].reshape(3, 3).copy()

    def solve(values: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
        for _ in range(30):  # damped Gauss-Newton on the rotation error
            error = _rotation_error(relative(values), target)
            jac = np.empty((3, len(values)))
            for k in range(len(values)):
                step = values.copy()
                step[k] += 1e-6
                jac[:, k] = (_rotation_error(relative(step), target) - error) / 1e-6
            delta = -np.linalg.solve(jac.T @ jac + 1e-6 * np.eye(len(values)), jac.T @ error)
            values = np.clip(values + delta, lo, hi)
            if np.abs(delta).max() < 1e-8:
                break
        return values, float(np.linalg.norm(_rotation_error(relative(values), target)))

    # Seeds across the ranges, for the first frame and wherever warm-starting fails: a shoulder at
    # rest is singular (its plane of elevation does nothing there), so no single start serves.
    seeds = np.stack(np.meshgrid(*[np.linspace(a, b, 5)[1:-1] for a, b in zip(lo, hi, strict=True)]), -1)
    seeds = seeds.reshape(-1, len(adr))
    values = model.qpos0[adr].copy()
    for t in range(len(angles)):
        osim = np.eye(3)
        for axis, angle in zip(group.axes, angles[t], strict=True):
            osim = osim @ _axis_angle(np.asarray(axis, dtype=np.float64), angle)
        target = P0.T @ W @ osim @ W.T @ P0 @ rest  # the child in the parent, as the angles turn it
        values, error = solve(values, target)
        if error > np.radians(0.5):
            values, error = min((solve(seed, target) for seed in seeds), key=lambda found: found[1])
        qpos[t, adr] = values


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    quat, mat = np.empty(4), np.empty(9)
    mujoco.mju_axisAngle2Quat(quat, axis, angle)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def _rotation_error(R: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The rotation vector taking `target` to `R` (zero when they agree)."""
    quat, vel = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(quat, (target.T @ R).ravel())
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


KNEE_COLUMNS = ("knee_angle_r", "knee_angle_l")
KNEE_FLEXION = ("auto", "positive", "negative")
"""How a source signs knee flexion: OpenSim's Rajagopal and MyoSuite models positive (BioMimic's
convention for tables), the gait2392 / gait2354 / gait10dof18musc family and OpenSim's tutorial
data negative; 'auto' reads it from the data (a knee flexed negative through most of a clip)."""


def knee_flexion_sign(table: dict, in_degrees: bool, stated: str, path: Path) -> tuple[float, str]:
    """(factor onto BioMimic's positive-flexion convention, note for the metadata or '')."""
    if stated not in KNEE_FLEXION:
        raise MotionFormatError(f"knee flexion must be one of {KNEE_FLEXION}, got {stated!r}")
    knees = [np.asarray(table[c], dtype=float) for c in KNEE_COLUMNS if c in table]
    if not knees:
        return 1.0, ""
    if stated != "auto":
        return (-1.0 if stated == "negative" else 1.0), f"{stated} (stated)"
    degrees = np.concatenate(knees) * (1.0 if in_degrees else 180.0 / np.pi)
    # Flexed negative most of the time and never far past straight: the gait2392 family's sign.
    if np.median(degrees) < -2.0 and degrees.max() < 15.0:
        warnings.warn(
            f"{path}: knee flexion is negative in this file (the gait2392 family's convention); "
            "flipped to positive (--source.knee-flexion states it)",
            stacklevel=3,
        )
        return -1.0, "negative (detected from the data), flipped"
    return 1.0, "positive (detected from the data)"


@guarded_loader
def load_opensim(
    path: str | os.PathLike, body: Body, fps: float | None = None, strict: bool = False, knee_flexion: str = "auto"
) -> Motion:
    """An OpenSim `.mot`/`.sto` coordinates file. Not strict by default: IK results name every
    coordinate of the subject's full model, and a leg body simply has fewer."""
    table, in_degrees = read_opensim_table(path)
    return table_to_motion(table, body, in_degrees, Path(path), fps, strict, "opensim", knee_flexion)


@guarded_loader
def load_angle_csv(
    path: str | os.PathLike, body: Body, angle_unit: str = "deg", fps: float | None = None, strict: bool = True
) -> Motion:
    """A CSV with a header of joint (or OpenSim coordinate) names and an optional `time` column."""
    if angle_unit not in ANGLE_UNITS:
        raise MotionFormatError(f"angle unit must be one of {ANGLE_UNITS}, got {angle_unit!r}")
    return table_to_motion(read_csv_table(path), body, angle_unit == "deg", Path(path), fps, strict, "csv")
