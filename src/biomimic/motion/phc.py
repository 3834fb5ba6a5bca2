"""PHC motion files: the joblib pickles the PHC / AssistMimic public code reads its reference
motions from, `{sequence: {"pose_aa": (T, 24, 3) or (T, 72) SMPL axis-angles (root first),
"root_trans_offset": (T, 3) root translation (z up), "beta": shape, "gender", "fps"}}`. Joint
positions come from the user's own SMPL model file, as for AMASS.

A pickle runs whatever code it names when it is read, so a PHC file is opened only with
`trust_pickle` (`--source.trust-pickle`), with a warning; retarget it once and keep the `.npz`
Motions `biomimic retarget` writes."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.markers import MarkerSet
from biomimic.motion.smpl import joint_markers, model_for, param_field

REQUIRED = ("pose_aa", "root_trans_offset")


@guarded_loader
def load_phc(
    path: str | os.PathLike,
    model_path: str | None = None,
    up_axis: str = "z",
    fps: float | None = None,
    trust_pickle: bool = False,
) -> list[tuple[str, MarkerSet]]:
    """Each sequence of a PHC motion file as SMPL joint positions, with its name."""
    path = Path(path)
    if not trust_pickle:
        raise MotionFormatError(
            f"{path}: a PHC motion file is a pickle, which can run code when it is read; if you trust it, "
            "read it with --source.trust-pickle (and keep the .npz that retargeting writes)"
        )
    warnings.warn(f"{path}: unpickling a PHC motion file (--source.trust-pickle)", stacklevel=2)
    import joblib

    try:
        data = joblib.load(path)  # only behind the trust_pickle opt-in
    except Exception as exc:
        raise MotionFormatError(f"{path}: not a readable joblib pickle ({exc})") from exc
    if not isinstance(data, dict) or not data:
        raise MotionFormatError(f"{path}: a PHC motion file maps sequence names to motions, got {type(data).__name__}")
    out = []
    for name, seq in data.items():
        where = Path(f"{path}[{name}]")
        if not isinstance(seq, dict) or any(k not in seq for k in REQUIRED):
            have = sorted(seq) if isinstance(seq, dict) else type(seq).__name__
            raise MotionFormatError(f"{where}: a PHC sequence needs {', '.join(REQUIRED)}; it has {have}")
        pose = param_field(seq, "pose_aa", where)
        if pose.ndim == 2 and pose.shape[1] == 72:
            pose = pose.reshape(len(pose), 24, 3)
        if pose.shape[1:] != (24, 3):
            raise MotionFormatError(f"{where}: 'pose_aa' must be (frames, 24, 3) or (frames, 72), got {pose.shape}")
        trans = param_field(seq, "root_trans_offset", where, (3,))
        if len(trans) != len(pose):
            raise MotionFormatError(f"{where}: 'pose_aa' has {len(pose)} frames but 'root_trans_offset' {len(trans)}")
        rate = float(seq.get("fps", fps or 0) or 0)
        if not 0 < rate <= 10_000:
            raise MotionFormatError(f"{where}: no frame rate ('fps'); pass it with --source.fps")
        betas = np.asarray(seq.get("beta", np.zeros(10)), dtype=np.float64).ravel()
        gender = seq.get("gender", "neutral")
        gender = {0: "neutral", 1: "male", 2: "female"}.get(gender, gender) if not isinstance(gender, str) else gender
        model = model_for(where, model_path, str(gender), "SMPL", trust_pickle)
        if model.num_joints != 24:
            joints = model.num_joints
            raise MotionFormatError(f"{where}: PHC poses are SMPL's 24 joints, the model {model.path} has {joints}")
        out.append((str(name), joint_markers(model, betas, pose, trans, rate, where, up_axis, "phc")))
    return out
