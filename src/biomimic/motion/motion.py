"""The `Motion` type: a reference trajectory for one body, stored as a `.npz` file.

Every array is per frame at `fps`. `qpos`/`qvel` follow the body model's layout (MuJoCo's
joint order, quaternion root, root linear velocity in the world frame and angular velocity in
the root frame, as `mj_differentiatePos` gives). A motion is validated on load and against the
body it is used with, and each failure names the array, frame or joint at fault.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from biomimic.atomic import atomic_open
from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.signals import resample_grid

SCHEMA_VERSION = 1
MAX_ABS_VALUE = 1e4
"""Bound on every position (m), angle (rad) and velocity (m/s, rad/s) of a Motion: beyond it a
value is a damaged file or a diverged solve, not motion."""
_REQUIRED = ("schema_version", "fps", "qpos", "qvel", "joint_names", "body", "metadata")


@dataclass
class Motion:
    fps: float
    qpos: np.ndarray  # (T, nq)
    qvel: np.ndarray  # (T, nv)
    joint_names: list[str]
    body: str
    site_names: list[str] = field(default_factory=list)
    site_pos: np.ndarray | None = None  # (T, S, 3), world frame
    # Root displacement added each time a cyclic motion wraps around; None: not cyclic.
    loop_offset: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)
    # (T, 2: right, left) stance flags from the source's own gait events, where it has them.
    stance: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.check()

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def duration(self) -> float:
        return self.num_frames / self.fps

    @property
    def cyclic(self) -> bool:
        return self.loop_offset is not None

    @classmethod
    def from_poses(cls, body, qpos: np.ndarray, fps: float, metadata: dict | None = None) -> Motion:
        """A motion of `body` (a compiled `Body`) from poses: velocities by central differences
        on the manifold, the body's mimic site positions."""
        from biomimic.motion.kinematics import finite_difference_qvel, site_poses

        return cls(
            fps=fps,
            qpos=qpos,
            qvel=finite_difference_qvel(body.model, qpos, fps),
            joint_names=body.joint_names,
            body=body.info.name,
            site_names=[n for n, _ in body.info.mimic_sites],
            site_pos=site_poses(body.model, qpos, body.mimic_site_ids)[0],
            metadata=dict(metadata or {}),
        )

    # --- validation -----------------------------------------------------------------------
    def check(self) -> None:
        """Internal consistency: shapes agree, values finite, fps sane."""
        if not np.isscalar(self.fps) and np.ndim(self.fps) != 0:
            raise MotionFormatError(f"fps must be a number, got array of shape {np.shape(self.fps)}")
        if not (np.isfinite(self.fps) and 1.0 <= float(self.fps) <= 10000.0):
            raise MotionFormatError(f"fps must be between 1 and 10000 frames per second, got {self.fps}")
        for name in ("qpos", "qvel"):
            arr = getattr(self, name)
            if not isinstance(arr, np.ndarray) or arr.ndim != 2:
                raise MotionFormatError(f"{name} must be a 2-D array (frames, values), got shape {np.shape(arr)}")
        if self.qpos.shape[0] != self.qvel.shape[0]:
            raise MotionFormatError(f"qpos has {self.qpos.shape[0]} frames but qvel has {self.qvel.shape[0]}")
        if self.qpos.shape[0] < 2:
            raise MotionFormatError(f"a motion needs at least 2 frames, got {self.qpos.shape[0]}")
        arrays = {"qpos": self.qpos, "qvel": self.qvel}
        if self.site_pos is not None:
            if self.site_pos.shape != (self.qpos.shape[0], len(self.site_names), 3):
                raise MotionFormatError(
                    f"site_pos must have shape (frames={self.qpos.shape[0]}, sites={len(self.site_names)}, 3), "
                    f"got {self.site_pos.shape}"
                )
            arrays["site_pos"] = self.site_pos
        for name, arr in arrays.items():
            if not np.issubdtype(arr.dtype, np.number):
                raise MotionFormatError(f"{name} must hold numbers, got {arr.dtype}")
            bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
            if bad.any():
                raise MotionFormatError(f"{name} has NaN or infinite values, first at frame {int(np.argmax(bad))}")
            far = np.abs(arr.reshape(arr.shape[0], -1)).max(axis=1) > MAX_ABS_VALUE
            if far.any():
                raise MotionFormatError(
                    f"{name} has values beyond {MAX_ABS_VALUE:g}, first at frame {int(np.argmax(far))}: "
                    "a damaged file or a diverged solve"
                )
        if self.loop_offset is not None:
            offset = np.asarray(self.loop_offset)
            if offset.shape != (3,) or not np.issubdtype(offset.dtype, np.number):
                raise MotionFormatError(f"loop_offset must be 3 numbers, got shape {offset.shape}")
            if not (np.isfinite(offset).all() and np.abs(offset).max() <= MAX_ABS_VALUE):
                raise MotionFormatError(f"loop_offset must be finite and within {MAX_ABS_VALUE:g} m, got {offset}")
        if self.stance is not None:
            if np.shape(self.stance) != (self.qpos.shape[0], 2) or np.asarray(self.stance).dtype != bool:
                raise MotionFormatError(
                    f"stance must be (frames={self.qpos.shape[0]}, 2) booleans (right, left), "
                    f"got {np.asarray(self.stance).dtype} {np.shape(self.stance)}"
                )
        if not isinstance(self.metadata, dict):
            raise MotionFormatError(f"metadata must be a JSON object, got {type(self.metadata).__name__}")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise MotionFormatError("joint_names has duplicates")

    def check_body(self, model: mujoco.MjModel) -> None:
        """The motion fits `model`: same joints in the same order, same qpos/qvel sizes."""
        model_joints = [model.joint(j).name for j in range(model.njnt)]
        unknown = [j for j in self.joint_names if j not in model_joints]
        if unknown:
            raise MotionFormatError(
                f"motion for body {self.body!r} names joints the model does not have: {unknown[:5]}"
                + (" ..." if len(unknown) > 5 else "")
            )
        if list(self.joint_names) != model_joints:
            missing = [j for j in model_joints if j not in self.joint_names]
            raise MotionFormatError(f"motion joints do not match the model's joint order; missing: {missing[:5]}")
        if self.qpos.shape[1] != model.nq or self.qvel.shape[1] != model.nv:
            raise MotionFormatError(
                f"motion has qpos width {self.qpos.shape[1]} / qvel width {self.qvel.shape[1]}, "
                f"model needs {model.nq} / {model.nv}"
            )

    # --- storage --------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically: a crash mid-write never leaves a truncated file at `path`. The
        motion is checked first, so nothing invalid is ever written."""
        self.check()
        return write_npz(path, self.to_arrays(), crash_label="motion")

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays of its .npz file."""
        arrays = {
            "schema_version": np.int64(SCHEMA_VERSION),
            "fps": np.float64(self.fps),
            "qpos": self.qpos.astype(np.float64),
            "qvel": self.qvel.astype(np.float64),
            "joint_names": np.array(self.joint_names, dtype=str),
            "body": np.array(self.body),
            "site_names": np.array(self.site_names, dtype=str),
            "metadata": np.array(json.dumps(self.metadata)),
        }
        if self.site_pos is not None:
            arrays["site_pos"] = self.site_pos.astype(np.float64)
        if self.loop_offset is not None:
            arrays["loop_offset"] = np.asarray(self.loop_offset, dtype=np.float64)
        if self.stance is not None:
            arrays["stance"] = np.asarray(self.stance, dtype=bool)
        return arrays

    @classmethod
    @guarded_loader
    def load(cls, path: str | os.PathLike) -> Motion:
        path = Path(path)
        return cls.from_arrays(read_npz(path, "motion"), path)

    @classmethod
    def from_arrays(cls, data: dict[str, np.ndarray], path: Path) -> Motion:
        """A Motion from the arrays of its .npz file (`path` names it in errors)."""
        missing = [k for k in _REQUIRED if k not in data]
        if missing:
            raise MotionFormatError(f"{path}: missing array(s) {missing}")
        version = data["schema_version"]
        if version.shape != () or not np.issubdtype(version.dtype, np.integer) or int(version) != SCHEMA_VERSION:
            raise MotionFormatError(f"{path}: schema version {version!r}, this BioMimic reads {SCHEMA_VERSION}")
        for key in ("fps", "body", "metadata"):
            if data[key].shape != ():
                raise MotionFormatError(f"{path}: {key!r} must be a single value, got shape {data[key].shape}")
        for key in ("joint_names", "site_names"):
            if key in data and (data[key].ndim != 1 or data[key].dtype.kind != "U"):
                raise MotionFormatError(
                    f"{path}: {key!r} must be a list of names, got {data[key].dtype} {data[key].shape}"
                )
        try:
            metadata = json.loads(str(data["metadata"]))
        except json.JSONDecodeError as exc:
            raise MotionFormatError(f"{path}: metadata is not valid JSON ({exc})") from exc
        try:
            return cls(
                fps=float(data["fps"]),
                qpos=data["qpos"],
                qvel=data["qvel"],
                joint_names=[str(s) for s in data["joint_names"]],
                body=str(data["body"]),
                site_names=[str(s) for s in data.get("site_names", [])],
                site_pos=data.get("site_pos"),
                loop_offset=data.get("loop_offset"),
                metadata=metadata,
                stance=data.get("stance"),
            )
        except MotionFormatError as exc:
            raise MotionFormatError(f"{path}: {exc}") from exc
        except (TypeError, ValueError) as exc:
            raise MotionFormatError(f"{path}: {exc}") from exc

    # --- time -----------------------------------------------------------------------------
    def resample(self, fps: float, model: mujoco.MjModel) -> Motion:
        """Resample to `fps` (e.g. the control rate): positions interpolated on the model's
        configuration manifold (quaternions stay unit), velocities and sites linearly."""
        if fps == self.fps:
            return self
        src_qpos, src_qvel, src_sites = self.qpos, self.qvel, self.site_pos
        if self.cyclic:
            # Interpolate across the wrap too, and keep the period exact (a tiny time warp).
            wrap = self.qpos[:1].copy()
            wrap[0, :3] += self.loop_offset
            src_qpos = np.concatenate([self.qpos, wrap])
            src_qvel = np.concatenate([self.qvel, self.qvel[:1]])
            if self.site_pos is not None:
                src_sites = np.concatenate([self.site_pos, self.site_pos[:1] + self.loop_offset])
            n_out = max(2, int(round(self.num_frames * fps / self.fps)))
            t = np.arange(n_out) * self.num_frames / n_out
            i0 = np.minimum(np.floor(t).astype(int), src_qpos.shape[0] - 2)
            w = (t - i0)[:, None]
        else:
            i0, w, n_out = resample_grid(self.num_frames, self.fps, fps)
            w = w[:, None]
        qpos = np.empty((n_out, self.qpos.shape[1]))
        dq = np.empty(model.nv)
        for k in range(n_out):
            mujoco.mj_differentiatePos(model, dq, 1.0, src_qpos[i0[k]], src_qpos[i0[k] + 1])
            qpos[k] = src_qpos[i0[k]]
            mujoco.mj_integratePos(model, qpos[k], dq, float(w[k, 0]))
        qvel = (1 - w) * src_qvel[i0] + w * src_qvel[i0 + 1]
        site_pos = None
        if src_sites is not None:
            site_pos = (1 - w[:, :, None]) * src_sites[i0] + w[:, :, None] * src_sites[i0 + 1]
        stance = None
        if self.stance is not None:  # the nearest source frame's flags
            src_stance = np.concatenate([self.stance, self.stance[:1]]) if self.cyclic else self.stance
            stance = src_stance[i0 + (w[:, 0] >= 0.5)]
        meta = dict(self.metadata, resampled_from_fps=self.fps)
        return Motion(
            fps=fps,
            qpos=qpos,
            qvel=qvel,
            joint_names=list(self.joint_names),
            body=self.body,
            site_names=list(self.site_names),
            site_pos=site_pos,
            loop_offset=self.loop_offset,
            metadata=meta,
            stance=stance,
        )

    def retimed(self, speed: float, model: mujoco.MjModel) -> Motion:
        """The same motion played `speed` times as fast, at the same frame rate: data
        augmentation for a policy that must also meet a faster or slower performer (one real
        get-up rises in 0.8 s, another in 0.4). Velocities scale with the speed; the path, the
        sites, the stance and the scene (a seat) are those of the original."""
        if not (np.isfinite(speed) and speed > 0):
            raise MotionFormatError(f"speed must be a positive finite number, got {speed}")
        played = replace(self, fps=self.fps * speed, qvel=self.qvel * speed)
        out = played.resample(self.fps, model)  # itself at speed 1
        name = self.metadata.get("name") or "motion"
        meta = dict(self.metadata, name=f"{name}_x{speed:g}", retimed_speed=speed)
        return replace(out, fps=self.fps, metadata=meta)


def write_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray], crash_label: str) -> Path:
    """Atomically, so a crash mid-write never leaves a truncated file at `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "wb", crash_label=crash_label) as f:
        np.savez_compressed(f, **arrays)
    return path


def read_npz(path: Path, kind: str) -> dict[str, np.ndarray]:
    """Every array of a .npz file, with no pickled objects allowed."""
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such {kind} file")
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except Exception as exc:  # zipfile, pickle and header errors all mean the same to a user
        raise MotionFormatError(f"{path}: not a readable .npz {kind} file ({exc})") from exc
