"""Motions and motion-capture files made by the code itself: for tests, benchmarks and ablations.

Nothing here is human data. A random smooth motion moves every independent joint of a body
within its range; its mimic sites, written as C3D markers, are a clip whose true answer is
known, so retargeting can be checked end to end (the round trip). The SMPL-like model file has
the structure of the official files (template, shape blend shapes, joint regressor, kinematic
tree) over a small made-up mesh, so the SMPL loaders can be tested without the licensed files.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from biomimic.bodies.registry import independent_joints
from biomimic.bodies.scene import Body
from biomimic.errors import ConfigError
from biomimic.motion.kinematics import SCALAR_JOINTS, JointCouplings, site_poses
from biomimic.motion.markers import MarkerSet
from biomimic.motion.motion import Motion
from biomimic.motion.quality import foot_heights, has_feet
from biomimic.motion.smpl import BODY_JOINTS, SMPLH_JOINTS, SMPLX_JOINTS


def random_motion(
    body: Body, seconds: float = 2.0, fps: float = 100.0, seed: int = 0, amplitude: float = 0.35
) -> Motion:
    """Every independent hinge/slide joint follows a sum of slow sinusoids inside its range
    (`amplitude`: the fraction of the range it sweeps). A free-root body stands: its root is
    lifted per frame so that the lower foot touches z = 0."""
    model = body.model
    rng = np.random.default_rng(seed)
    T = max(2, int(round(seconds * fps)))
    t = np.arange(T) / fps
    qpos = np.tile(model.qpos0, (T, 1))
    for j in independent_joints(model):
        if int(model.jnt_type[j]) not in SCALAR_JOINTS:
            continue
        lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-0.5, 0.5)
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        wave = sum(
            rng.uniform(0.3, 1.0) * np.sin(2 * np.pi * rng.uniform(0.2, 1.0) * t + rng.uniform(0, 2 * np.pi))
            for _ in range(3)
        )
        # Centred between the range and the default pose, squashed so it never reaches a limit.
        centre = 0.5 * (mid + np.clip(model.qpos0[model.jnt_qposadr[j]], lo, hi))
        swing = amplitude * half * np.tanh(wave / 1.5)
        qpos[:, model.jnt_qposadr[j]] = np.clip(centre + swing, lo + 0.02 * half, hi - 0.02 * half)
    JointCouplings(model).apply(qpos)
    if has_feet(body):
        qpos[:, 2] -= foot_heights(model, qpos).min(axis=1)
    meta = {"name": f"random_{seed}", "source": "biomimic.motion.synthetic.random_motion", "seed": seed}
    return Motion.from_poses(body, qpos, fps, meta)


def site_markers(body: Body, motion: Motion, with_rotations: bool = True) -> MarkerSet:
    """The body's mimic sites along `motion`, as a marker set named by site."""
    pos, mat = site_poses(body.model, motion.qpos, body.mimic_site_ids)
    names = [n for n, _ in body.info.mimic_sites]
    from biomimic.motion.retarget import SITE_FRAMES

    meta = {"format": "sites", "frame": SITE_FRAMES}
    return MarkerSet(motion.fps, names, pos, mat if with_rotations else None, f"{motion.body} sites", meta)


def write_trc(markers: MarkerSet, path: str | os.PathLike, unit: str = "mm") -> Path:
    """Write marker positions as an OpenSim TRC file (y up, in `unit`; a NaN marker's fields empty)."""
    from biomimic.motion.markers import unit_scale, up_rotation

    pos = markers.positions @ up_rotation("y") / unit_scale(unit)  # z up -> y up: the inverse rotation
    T, M = pos.shape[:2]
    head = [
        f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{markers.fps:.2f}\t{markers.fps:.2f}\t{T}\t{M}\t{unit}\t{markers.fps:.2f}\t1\t{T}",
        "Frame#\tTime\t" + "\t\t\t".join(markers.names),
        "\t\t" + "\t".join(f"{a}{k + 1}" for k in range(M) for a in "XYZ"),
        "",
    ]
    rows = []
    for t in range(T):
        cells = ["" if np.isnan(v) else f"{v:.4f}" for v in pos[t].ravel()]
        rows.append(f"{t + 1}\t{t / markers.fps:.5f}\t" + "\t".join(cells))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(head + rows) + "\n")
    return path


def write_c3d(markers: MarkerSet, path: str | os.PathLike, unit: str = "mm") -> Path:
    """Write marker positions to a C3D file (z up, in `unit`) with ezc3d."""
    import ezc3d

    from biomimic.motion.markers import unit_scale

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = np.array([float(markers.fps)])
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(markers.names)
    c.add_parameter("POINT", "UNITS", unit)
    pts = np.ones((4, len(markers.names), markers.num_frames))
    pts[:3] = (markers.positions / unit_scale(unit)).transpose(2, 1, 0)
    c["data"]["points"] = pts
    tmp = path.with_name(f".{path.stem}.tmp.c3d")  # ezc3d insists on the .c3d suffix
    c.write(str(tmp))
    os.replace(tmp, path)
    return path


# Rest joint positions of a generic 1.7 m adult in SMPL's own frame (y up, x to the subject's
# left, z forward), T-pose; hand joints extend along the arms.
_REST = {
    "pelvis": (0.0, 0.0, 0.0), "left_hip": (0.07, -0.09, 0.0), "right_hip": (-0.07, -0.09, 0.0),
    "spine1": (0.0, 0.11, -0.02), "left_knee": (0.10, -0.47, 0.0), "right_knee": (-0.10, -0.47, 0.0),
    "spine2": (0.0, 0.24, 0.0), "left_ankle": (0.09, -0.88, -0.04), "right_ankle": (-0.09, -0.88, -0.04),
    "spine3": (0.0, 0.30, 0.02), "left_foot": (0.11, -0.94, 0.09), "right_foot": (-0.11, -0.94, 0.09),
    "neck": (0.0, 0.52, -0.01), "left_collar": (0.08, 0.43, 0.0), "right_collar": (-0.08, 0.43, 0.0),
    "head": (0.0, 0.60, 0.05), "left_shoulder": (0.18, 0.46, -0.01), "right_shoulder": (-0.18, 0.46, -0.01),
    "left_elbow": (0.44, 0.45, -0.03), "right_elbow": (-0.44, 0.45, -0.03),
    "left_wrist": (0.69, 0.45, -0.03), "right_wrist": (-0.69, 0.45, -0.03),
    "jaw": (0.0, 0.58, 0.08), "left_eye": (0.03, 0.66, 0.09), "right_eye": (-0.03, 0.66, 0.09),
}  # fmt: skip
_BODY_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]


def _tree(names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Rest positions and parents for a joint list (SMPL-H or SMPL-X order)."""
    parents = list(_BODY_PARENTS)
    rest = [_REST[n] for n in BODY_JOINTS]
    for name in names[len(BODY_JOINTS) :]:
        if name in ("left_hand", "right_hand"):  # plain SMPL: one joint per hand, beyond the wrist
            side = name.split("_")[0]
            parents.append(BODY_JOINTS.index(f"{side}_wrist"))
            rest.append(((0.77 if side == "left" else -0.77), 0.45, -0.03))
            continue
        if name in ("jaw", "left_eye", "right_eye"):
            parents.append(BODY_JOINTS.index("head"))
            rest.append(_REST[name])
            continue
        side, finger = name.split("_", 1)
        k = int(finger[-1])
        wrist = BODY_JOINTS.index(f"{side}_wrist")
        parents.append(wrist if k == 1 else names.index(f"{side}_{finger[:-1]}{k - 1}"))
        sign = 1.0 if side == "left" else -1.0
        row = ("index", "middle", "pinky", "ring", "thumb").index(finger[:-1])
        rest.append((sign * (0.72 + 0.025 * k), 0.45, -0.03 + 0.015 * (row - 2)))
    return np.array(rest), np.array(parents)


def write_smpl_like_model(path: str | os.PathLike, family: str = "SMPLH", num_betas: int = 10, seed: int = 0) -> Path:
    """A model file with the official arrays (v_template, shapedirs, J_regressor, kintree_table,
    weights, f) over a small mesh: a few vertices scattered around each joint, which the joint
    regressor averages back to the joint. Shape blend shapes stretch the body (beta 0: height)."""
    names = {"SMPLX": SMPLX_JOINTS, "SMPL": BODY_JOINTS + ["left_hand", "right_hand"]}.get(family.upper(), SMPLH_JOINTS)
    rest, parents = _tree(list(names))
    rng = np.random.default_rng(seed)
    per_joint = 6
    offsets = rng.normal(scale=0.02, size=(len(names), per_joint, 3))
    offsets -= offsets.mean(axis=1, keepdims=True)  # each joint is exactly the mean of its vertices
    verts = (rest[:, None, :] + offsets).reshape(-1, 3)
    V, J = len(verts), len(names)
    regressor = np.zeros((J, V))
    for j in range(J):
        regressor[j, j * per_joint : (j + 1) * per_joint] = 1.0 / per_joint
    shapedirs = np.zeros((V, 3, num_betas))
    shapedirs[:, 1, 0] = 0.05 * verts[:, 1]  # taller/shorter about the pelvis
    shapedirs[:, 0, 1] = 0.05 * verts[:, 0]  # wider/narrower
    shapedirs[:, :, 2:] = rng.normal(scale=0.002, size=(V, 3, num_betas - 2))
    kintree = np.stack([np.where(parents < 0, 2**32 - 1, parents), np.arange(J)]).astype(np.int64)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path,
        v_template=verts,
        shapedirs=shapedirs,
        J_regressor=regressor,
        kintree_table=kintree,
        weights=np.repeat(np.eye(J), per_joint, axis=0),
        f=np.arange(3 * (V // 3)).reshape(-1, 3),
    )
    return path


def walk_variation(body: Body, seconds: float, fps: float, seed: int) -> Motion:
    """A piece of the body's bundled walk, started at a random phase, slowed or sped up by up to
    15 %, turned to a random heading and moved on the floor: realistic clips that differ."""
    from biomimic.motion.library import load_motion

    rng = np.random.default_rng(seed)
    walk = load_motion("walk", body.info.name)
    tempo = rng.uniform(0.85, 1.15)
    timed = Motion(walk.fps * tempo, walk.qpos, walk.qvel, walk.joint_names, walk.body, loop_offset=walk.loop_offset)
    qpos = timed.resample(fps, body.model).qpos
    T = max(2, int(round(seconds * fps)))
    start = int(rng.integers(0, max(1, len(qpos) - T)))
    qpos = qpos[start : start + T].copy()
    yaw = rng.uniform(-np.pi, np.pi)
    c, s_ = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    qpos[:, :2] -= qpos[0, :2]
    qpos[:, :3] = qpos[:, :3] @ R.T + [*rng.uniform(-2, 2, size=2), 0.0]
    turn = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    for t in range(T):
        mujoco.mju_mulQuat(qpos[t, 3:7], turn, qpos[t, 3:7].copy())
    return Motion.from_poses(
        body, qpos, fps, {"name": f"walk_{seed}", "tempo": tempo, "heading_rad": yaw, "seed": seed}
    )


CLIP_KINDS = ("walk", "random")


def write_clips(
    out: str | os.PathLike, body_name: str, count: int, seconds: float, fps: float, seed: int = 0, kind: str = "walk"
) -> list[Path]:
    """`count` generated clips of a body written as C3D files of its mimic sites (in mm):
    variations of its bundled walk, or random joint motions (whose feet slide: the quality
    report flags them)."""
    from biomimic.bodies import load_body

    if kind not in CLIP_KINDS:
        raise ConfigError(f"kind must be one of {CLIP_KINDS}, got {kind!r}")
    body = load_body(body_name)
    out = Path(out)
    paths = []
    for k in range(count):
        make = walk_variation if kind == "walk" else random_motion
        motion = make(body, seconds, fps, seed=seed + k)
        paths.append(write_c3d(site_markers(body, motion, with_rotations=False), out / f"{kind}_{seed + k:04d}.c3d"))
    return paths
