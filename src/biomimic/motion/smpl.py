"""SMPL-family motion files (AMASS SMPL-H, SMPL-X parameters) to joint trajectories.

Joint positions need the subject's body shape, which lives in the user's own licensed model
file (never shipped with BioMimic). Forward kinematics is written here in numpy rather than
taken from the `smplx` package: only joints are needed (no mesh skinning, no pose blend
shapes, which do not move joints), it runs on a whole clip in one vectorized pass, and it reads
the plain `.npz`/`.pkl` arrays without torch or chumpy.

Joints are regressed from the shaped rest mesh, `J = J_regressor (v_template + shapedirs betas)`,
then posed along the kinematic tree with axis-angle rotations.
"""

from __future__ import annotations

import os
import pickle
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.markers import REST_ROTATION, MarkerSet

MODEL_PATH_ENV = "BIOMIMIC_SMPL_MODEL"
MODEL_ARRAYS = ("v_template", "shapedirs", "J_regressor", "kintree_table")

BODY_JOINTS = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
]  # fmt: skip
_FINGERS = [f"{f}{k}" for f in ("index", "middle", "pinky", "ring", "thumb") for k in (1, 2, 3)]
HAND_JOINTS = [f"left_{f}" for f in _FINGERS] + [f"right_{f}" for f in _FINGERS]
SMPLH_JOINTS = BODY_JOINTS + HAND_JOINTS  # 52
SMPLX_JOINTS = BODY_JOINTS + ["jaw", "left_eye", "right_eye"] + HAND_JOINTS  # 55
_FPS_KEYS = ("mocap_framerate", "mocap_frame_rate", "fps", "frame_rate")


@dataclass
class SMPLModel:
    """The arrays of an SMPL-family model file that joint positions depend on."""

    v_template: np.ndarray  # (V, 3)
    shapedirs: np.ndarray  # (V, 3, B)
    J_regressor: np.ndarray  # (J, V)
    parents: np.ndarray  # (J,), -1 for the root
    path: str = ""

    @property
    def num_joints(self) -> int:
        return int(self.J_regressor.shape[0])

    @property
    def joint_names(self) -> list[str]:
        if self.num_joints == len(SMPLX_JOINTS):
            return list(SMPLX_JOINTS)
        if self.num_joints == len(SMPLH_JOINTS):
            return list(SMPLH_JOINTS)
        if self.num_joints == 24:  # plain SMPL: hands are one joint each
            return BODY_JOINTS + ["left_hand", "right_hand"]
        return [f"joint{i}" for i in range(self.num_joints)]

    def rest_joints(self, betas: np.ndarray) -> np.ndarray:
        betas = np.asarray(betas, dtype=np.float64).ravel()
        n = min(len(betas), self.shapedirs.shape[2])
        verts = self.v_template + self.shapedirs[:, :, :n] @ betas[:n]
        return self.J_regressor @ verts

    def forward(self, betas: np.ndarray, pose: np.ndarray, trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions (T, J, 3) and rotations (T, J, 3, 3) from axis-angle `pose`
        (T, J, 3) and root translation `trans` (T, 3)."""
        rest = self.rest_joints(betas)
        local = rodrigues(pose)
        T, J = pose.shape[:2]
        rot = np.empty((T, J, 3, 3))
        pos = np.empty((T, J, 3))
        for j in range(J):  # along the tree; each step is vectorized over frames
            p = self.parents[j]
            if p < 0:
                rot[:, j] = local[:, j]
                pos[:, j] = rest[j] + trans
            else:
                rot[:, j] = rot[:, p] @ local[:, j]
                pos[:, j] = pos[:, p] + rot[:, p] @ (rest[j] - rest[p])
        return pos, rot


def rodrigues(axis_angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from axis-angle vectors (..., 3)."""
    theta = np.linalg.norm(axis_angle, axis=-1, keepdims=True)
    axis = axis_angle / np.where(theta > 1e-12, theta, 1.0)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    K = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(axis.shape[:-1] + (3, 3))
    s, c = np.sin(theta)[..., None], np.cos(theta)[..., None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _as_dense(value) -> np.ndarray:
    if hasattr(value, "toarray"):  # scipy sparse J_regressor in the official .pkl files
        value = value.toarray()
    return np.asarray(value, dtype=np.float64)


@guarded_loader
def load_smpl_model(path: str | os.PathLike, trust_pickle: bool = False) -> SMPLModel:
    """The model's arrays from an `.npz`, or from a `.pkl` only with `trust_pickle`: reading a
    pickle runs whatever code the file names, so an untrusted one must never be opened."""
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(
            f"SMPL model file {path} does not exist (setting: --source.smpl-model or ${MODEL_PATH_ENV})"
        )
    if path.suffix == ".pkl" and not trust_pickle:
        raise MotionFormatError(
            f"{path}: a .pkl model file can run code when it is read, so BioMimic does not open it by itself; "
            f"convert it once to .npz (arrays {', '.join(MODEL_ARRAYS)}), or pass --source.trust-pickle "
            "if you trust where the file came from"
        )
    try:
        if path.suffix == ".pkl":
            warnings.warn(f"{path}: unpickling a model file (--source.trust-pickle)", stacklevel=2)
            with path.open("rb") as f:
                data = pickle.load(f, encoding="latin1")  # only behind the trust_pickle opt-in
        else:
            with np.load(path, allow_pickle=False) as f:
                data = {k: f[k] for k in f.files}
    except ModuleNotFoundError as exc:
        raise MotionFormatError(
            f"{path}: this .pkl needs the {exc.name!r} package to unpickle; convert it to .npz "
            "(the arrays v_template, shapedirs, J_regressor, kintree_table)"
        ) from exc
    except Exception as exc:
        raise MotionFormatError(f"{path}: not a readable SMPL model file ({exc})") from exc
    missing = [k for k in MODEL_ARRAYS if k not in data]
    if missing:
        raise MotionFormatError(f"{path}: SMPL model file lacks {missing}")
    v = _as_dense(data["v_template"])
    shapedirs = _as_dense(data["shapedirs"])
    J_reg = _as_dense(data["J_regressor"])
    parents = np.asarray(data["kintree_table"], dtype=np.int64)[0].copy()
    parents[0] = -1
    if (
        v.ndim != 2
        or v.shape[1] != 3
        or shapedirs.ndim != 3
        or shapedirs.shape[:2] != v.shape
        or J_reg.ndim != 2
        or J_reg.shape[1] != v.shape[0]
    ):
        raise MotionFormatError(
            f"{path}: inconsistent model arrays: v_template {v.shape}, shapedirs {shapedirs.shape}, "
            f"J_regressor {J_reg.shape}"
        )
    if len(parents) != J_reg.shape[0] or np.any(parents[1:] >= np.arange(1, len(parents))) or np.any(parents[1:] < 0):
        raise MotionFormatError(f"{path}: kintree_table must list each joint's parent before it")
    for name, arr in (("v_template", v), ("shapedirs", shapedirs), ("J_regressor", J_reg)):
        if not np.isfinite(arr).all():
            raise MotionFormatError(f"{path}: SMPL model array {name!r} has NaN or infinite values")
    return SMPLModel(v, shapedirs, J_reg, parents, str(path))


def resolve_model_path(model_path: str | None, gender: str, family: str) -> Path:
    """The model file for `gender`: `model_path` (or ${BIOMIMIC_SMPL_MODEL}) is a file, or a folder
    laid out as the official downloads are (`smplh/male/model.npz`, `SMPLX_MALE.npz`, ...)."""
    setting = model_path or os.environ.get(MODEL_PATH_ENV)
    if not setting:
        raise MotionFormatError(
            f"{family} files need your own licensed SMPL-family model file to compute joint positions; "
            f"set it with --source.smpl-model PATH or the environment variable {MODEL_PATH_ENV}"
        )
    root = Path(setting).expanduser()
    if root.is_file():
        return root
    g = gender.lower() if gender else "neutral"
    candidates = [
        root / g / "model.npz",
        root / family.lower() / g / "model.npz",
        *(root / f"{family.upper()}_{g.upper()}.{ext}" for ext in ("npz", "pkl")),
        *(root / family.lower() / f"{family.upper()}_{g.upper()}.{ext}" for ext in ("npz", "pkl")),
    ]
    for c in candidates:
        if c.is_file():
            return c
    raise MotionFormatError(
        f"no {family} model for gender {g!r} under {root} (setting: --source.smpl-model or ${MODEL_PATH_ENV}); "
        f"looked for {', '.join(str(c.relative_to(root)) for c in candidates)}"
    )


def model_for(clip: Path, model_path: str | None, gender: str, family: str, trust_pickle: bool) -> SMPLModel:
    """The clip's model, with the clip named in any error (a folder job has many clips)."""
    try:
        return load_smpl_model(resolve_model_path(model_path, gender, family), trust_pickle)
    except MotionFormatError as exc:
        raise MotionFormatError(f"{clip}: {exc}") from exc


def _read_params(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except Exception as exc:
        raise MotionFormatError(f"{path}: not a readable .npz parameter file ({exc})") from exc


def param_field(data: dict, key: str, path: Path, shape_tail: tuple[int, ...] | None = None) -> np.ndarray:
    if key not in data:
        raise MotionFormatError(f"{path}: missing field {key!r} (has {', '.join(sorted(data))})")
    arr = np.asarray(data[key], dtype=np.float64)
    if shape_tail is not None and (arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail):
        raise MotionFormatError(
            f"{path}: field {key!r} must have shape (frames, {', '.join(map(str, shape_tail))}), got {arr.shape}"
        )
    bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1) if arr.ndim else ~np.isfinite(arr[None])
    if bad.any():
        raise MotionFormatError(
            f"{path}: field {key!r} has NaN or infinite values, first at frame {int(np.argmax(bad))}"
        )
    return arr


def _frame_rate(data: dict, path: Path, fps: float | None) -> float:
    for key in _FPS_KEYS:
        if key in data:
            rate = np.asarray(data[key], dtype=np.float64)
            if rate.size != 1 or not (np.isfinite(rate.item()) and 0 < rate.item() <= 10_000):
                raise MotionFormatError(
                    f"{path}: field {key!r} must be a frame rate in (0, 10000], got {rate.ravel()[:3]}"
                )
            return float(rate.item())
    if fps:
        return float(fps)
    raise MotionFormatError(f"{path}: no frame rate field ({', '.join(_FPS_KEYS)}); pass the rate with --source.fps")


def _gender(data: dict) -> str:
    g = data.get("gender", np.array("neutral"))
    g = g.item() if hasattr(g, "item") else g
    return g.decode() if isinstance(g, bytes) else str(g)


def is_smplh(data: dict) -> bool:
    return "poses" in data and "trans" in data


def is_smplx(data: dict) -> bool:
    return "pose_body" in data and "root_orient" in data


@guarded_loader
def load_amass(
    path: str | os.PathLike,
    model_path: str | None = None,
    up_axis: str = "z",
    fps: float | None = None,
    trust_pickle: bool = False,
) -> MarkerSet:
    """An AMASS SMPL-H clip (`poses` (T, 156), `trans`, `betas`, `gender`, `mocap_framerate`)."""
    path = Path(path)
    data = _read_params(path)
    if not is_smplh(data):
        raise MotionFormatError(
            f"{path}: not an AMASS SMPL-H file: needs 'poses' and 'trans' (has {', '.join(sorted(data))})"
        )
    poses = param_field(data, "poses", path)
    if poses.ndim != 2 or poses.shape[1] % 3:
        raise MotionFormatError(f"{path}: field 'poses' must have shape (frames, 3 x joints), got {poses.shape}")
    trans = param_field(data, "trans", path, (3,))
    if len(trans) != len(poses):
        raise MotionFormatError(f"{path}: 'poses' has {len(poses)} frames but 'trans' has {len(trans)}")
    betas = param_field(data, "betas", path) if "betas" in data else np.zeros(10)
    rate = _frame_rate(data, path, fps)
    model = model_for(path, model_path, _gender(data), "SMPLH", trust_pickle)
    pose = poses.reshape(len(poses), -1, 3)
    if pose.shape[1] < model.num_joints:
        raise MotionFormatError(
            f"{path}: 'poses' has {pose.shape[1]} joints, the model {model.path} has {model.num_joints}"
        )
    return joint_markers(model, betas, pose[:, : model.num_joints], trans, rate, path, up_axis, "amass_smplh")


_PER_PERSON = {"root_orient": 2, "pose_body": 2, "pose_hand": 2, "pose_jaw": 2, "pose_eye": 2, "trans": 2, "betas": 1}


@guarded_loader
def smplx_people(path: str | os.PathLike) -> int:
    """How many people an SMPL-X parameter file holds: two-person data (e.g. a supporter and a
    recipient) stacks each field along a leading person axis, (P, T, ...)."""
    data = _read_params(Path(path))
    if not is_smplx(data):
        raise MotionFormatError(f"{path}: not an SMPL-X parameter file: needs 'root_orient' and 'pose_body'")
    return int(data["root_orient"].shape[0]) if np.ndim(data["root_orient"]) == 3 else 1


@guarded_loader
def load_smplx(
    path: str | os.PathLike,
    model_path: str | None = None,
    up_axis: str = "z",
    fps: float | None = None,
    person: int | None = None,
    trust_pickle: bool = False,
) -> MarkerSet:
    """SMPL-X parameters (`root_orient`, `pose_body`, `pose_hand`, `trans`, `betas`[, `pose_jaw`,
    `pose_eye`]), of one person; `person` picks one from a multi-person file."""
    path = Path(path)
    data = _read_params(path)
    people = smplx_people(path)
    if people > 1 or person is not None:
        if person is None:
            raise MotionFormatError(f"{path}: holds {people} people; choose one with person=0..{people - 1}")
        if not 0 <= person < people:
            raise MotionFormatError(f"{path}: person {person} out of range, the file holds {people}")
        if people > 1:
            data = {
                k: (v[person] if k in _PER_PERSON and np.ndim(v) == _PER_PERSON[k] + 1 else v) for k, v in data.items()
            }
            gender = data.get("gender")
            if gender is not None and np.ndim(gender) == 1:
                data["gender"] = gender[person]
    root = param_field(data, "root_orient", path, (3,))
    T = len(root)
    body = param_field(data, "pose_body", path, (63,))
    hand = param_field(data, "pose_hand", path, (90,)) if "pose_hand" in data else np.zeros((T, 90))
    jaw = param_field(data, "pose_jaw", path, (3,)) if "pose_jaw" in data else np.zeros((T, 3))
    eye = param_field(data, "pose_eye", path, (6,)) if "pose_eye" in data else np.zeros((T, 6))
    trans = param_field(data, "trans", path, (3,))
    for key, arr in (("pose_body", body), ("pose_hand", hand), ("trans", trans)):
        if len(arr) != T:
            raise MotionFormatError(f"{path}: 'root_orient' has {T} frames but {key!r} has {len(arr)}")
    betas = param_field(data, "betas", path) if "betas" in data else np.zeros(10)
    if betas.ndim == 2:  # per-frame betas in some exports: the subject's shape is constant
        betas = betas[0]
    rate = _frame_rate(data, path, fps)
    model = model_for(path, model_path, _gender(data), "SMPLX", trust_pickle)
    if model.num_joints != len(SMPLX_JOINTS):
        raise MotionFormatError(
            f"{path}: SMPL-X parameters need a 55-joint SMPL-X model, {model.path} has {model.num_joints}"
        )
    pose = np.concatenate([root, body, jaw, eye, hand], axis=1).reshape(T, -1, 3)
    markers = joint_markers(model, betas, pose, trans, rate, path, up_axis, "smplx")
    if people > 1:
        markers.metadata["person"] = person
    return markers


def joint_markers(model, betas, pose, trans, fps, path, up_axis, kind) -> MarkerSet:
    pos, rot = model.forward(betas, pose, trans)
    meta = {"format": kind, "model_file": Path(model.path).name, "num_betas": int(np.size(betas)),
            REST_ROTATION: np.eye(3).tolist()}  # fmt: skip
    return MarkerSet(fps, model.joint_names, pos, rot, str(path), meta).to_world("m", up_axis)
