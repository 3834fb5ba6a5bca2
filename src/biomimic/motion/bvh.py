"""BVH (Biovision hierarchy) files to joint trajectories.

Any channel order per joint is honoured: rotations compose in the order the channels are
listed (`Zrotation Xrotation Yrotation` is R = Rz Rx Ry), and position channels, where a joint
has them, give its translation in the parent frame in place of the OFFSET (as exporters write
the root). Units and up axis are the caller's to state: BVH files do not record them.
Written here because the PyPI BVH readers either skip channel-order edge cases or pull in
large dependencies; the format is small.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.kinematics import axis_rotation
from biomimic.motion.markers import REST_ROTATION, MarkerSet

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
MAX_DEPTH = 200  # joints below the root; a human skeleton has under 30


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    channel_start: int = 0


class _Parser:
    def __init__(self, text: str, path: Path):
        self.tokens = text.split()
        self.i = 0
        self.path = path
        self.joints: list[_Joint] = []
        self.num_channels = 0

    def error(self, what: str) -> MotionFormatError:
        return MotionFormatError(f"{self.path}: {what} (at token {self.i}: {self.peek()!r})")

    def peek(self) -> str:
        return self.tokens[self.i] if self.i < len(self.tokens) else "<end of file>"

    def take(self, expected: str | None = None) -> str:
        tok = self.peek()
        if expected is not None and tok.upper() != expected.upper():
            raise self.error(f"expected {expected!r}")
        self.i += 1
        return tok

    def number(self, what: str) -> float:
        tok = self.take()
        try:
            value = float(tok)
        except ValueError:
            self.i -= 1
            raise self.error(f"expected a number for {what}") from None
        if not np.isfinite(value):
            self.i -= 1
            raise self.error(f"{what} must be finite")
        return value

    def count(self, what: str, low: int, high: int) -> int:
        value = self.number(what)
        if not (value.is_integer() and low <= value <= high):
            self.i -= 1
            raise self.error(f"{what} must be a whole number in [{low}, {high}], got {value}")
        return int(value)

    def joint(self, parent: int, name: str, depth: int = 0) -> None:
        if depth > MAX_DEPTH:
            raise self.error(f"the joint hierarchy is deeper than {MAX_DEPTH} levels at {name!r}")
        self.take("{")
        self.take("OFFSET")
        offset = np.array([self.number(f"OFFSET of {name}") for _ in range(3)])
        index = len(self.joints)
        joint = _Joint(name, parent, offset)
        self.joints.append(joint)
        if self.peek().upper() == "CHANNELS":
            self.take()
            n = self.count(f"CHANNELS count of {name}", 0, len(_CHANNELS))
            for _ in range(n):
                ch = self.take()
                if ch not in _CHANNELS:
                    raise self.error(f"joint {name!r} has unknown channel {ch!r}; known: {', '.join(_CHANNELS)}")
                joint.channels.append(ch)
            joint.channel_start = self.num_channels
            self.num_channels += n
        while self.peek() != "}":
            kind = self.take().upper()
            if kind == "JOINT":
                self.joint(index, self.take(), depth + 1)
            elif kind == "END":
                self.take("Site")
                self.end_site(index)
            else:
                self.i -= 1
                raise self.error(f"expected JOINT, End Site or '}}' inside {name!r}")
        self.take("}")

    def end_site(self, parent: int) -> None:
        self.take("{")
        self.take("OFFSET")
        name = f"{self.joints[parent].name}_end"
        offset = np.array([self.number(f"OFFSET of {name}") for _ in range(3)])
        self.take("}")
        self.joints.append(_Joint(name, parent, offset))

    def parse(self) -> tuple[list[_Joint], float, np.ndarray]:
        self.take("HIERARCHY")
        self.take("ROOT")
        self.joint(-1, self.take())
        self.take("MOTION")
        self.take("Frames:")
        frames = self.count("Frames", 0, 10**8)
        self.take("Frame")
        self.take("Time:")
        frame_time = self.number("Frame Time")
        if not (np.isfinite(frame_time) and 1e-5 <= frame_time <= 10):
            raise self.error(f"Frame Time must be a positive number of seconds (1e-5 to 10), got {frame_time}")
        values = self.tokens[self.i :]
        expected = frames * self.num_channels
        if len(values) != expected:
            got = len(values) / self.num_channels if self.num_channels else 0
            raise MotionFormatError(
                f"{self.path}: header says {frames} frames of {self.num_channels} channels, "
                f"the data holds {got:.2f} frames ({len(values)} values)"
            )
        try:
            data = np.array(values, dtype=np.float64).reshape(frames, self.num_channels)
        except ValueError:
            bad = next(k for k, v in enumerate(values) if not _is_number(v))
            raise MotionFormatError(
                f"{self.path}: frame {bad // self.num_channels}, channel {bad % self.num_channels}: "
                f"{values[bad]!r} is not a number"
            ) from None
        bad = ~(np.isfinite(data) & (np.abs(data) < 1e7)).all(axis=1)
        if bad.any():
            raise MotionFormatError(f"{self.path}: NaN, infinite or absurd value in frame {int(np.argmax(bad))}")
        return self.joints, 1.0 / frame_time, data


def rest_pose_frame(joints: list[_Joint], data: np.ndarray) -> bool:
    """Whether frame 0 is a rest pose rather than motion: the CMU release (and others written by
    MotionBuilder) put the skeleton's reference pose there, root rotation exactly zero, and the
    clip jumps from it to its first real frame. Detected as: root rotation channels all zero,
    and a jump to frame 1 (angles wrapped) over 30 deg and over three times any later change."""
    root = joints[0]
    rotations = [root.channel_start + k for k, c in enumerate(root.channels) if c.endswith("rotation")]
    if data.shape[0] < 3 or not rotations or np.any(data[0, rotations] != 0.0):
        return False
    angles = [j.channel_start + k for j in joints for k, c in enumerate(j.channels) if c.endswith("rotation")]
    step = np.abs(np.diff(data[:, angles], axis=0))
    step = np.minimum(step, 360.0 - step % 360.0)  # 359 deg is a 1 deg turn written the other way
    first, later = step[0].max(), np.percentile(step[1:].max(axis=1), 99)
    return bool(first > 30.0 and first > 3.0 * later)


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


@guarded_loader
def load_bvh(path: str | os.PathLike, unit: str = "cm", up_axis: str = "y") -> MarkerSet:
    """World positions and orientations of every joint (and End Site, named `<parent>_end`)."""
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such BVH file")
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is not a token
    except UnicodeDecodeError as exc:
        raise MotionFormatError(f"{path}: not a text BVH file ({exc})") from exc
    joints, fps, data = _Parser(text, path).parse()
    rest = rest_pose_frame(joints, data)
    if rest:
        data = data[1:]
        warnings.warn(f"{path}: frame 0 is a rest pose (as in the CMU BVH release), left out", stacklevel=2)
    T = data.shape[0]
    if T < 2:
        raise MotionFormatError(f"{path}: needs at least 2 frames, has {T}")
    pos = np.empty((T, len(joints), 3))
    rot = np.empty((T, len(joints), 3, 3))
    for j, joint in enumerate(joints):
        local_rot = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
        translation = np.broadcast_to(joint.offset, (T, 3)).copy()
        position_channels = [c for c in joint.channels if c.endswith("position")]
        if position_channels:
            translation = np.zeros((T, 3)) if len(position_channels) == 3 else translation
        for k, ch in enumerate(joint.channels):
            value = data[:, joint.channel_start + k]
            axis = ch[0]
            if ch.endswith("position"):
                translation[:, "XYZ".index(axis)] = value
            else:
                local_rot = local_rot @ axis_rotation("XYZ".index(axis), np.deg2rad(value))
        if joint.parent < 0:
            rot[:, j], pos[:, j] = local_rot, translation
        else:
            parent_rot = rot[:, joint.parent]
            rot[:, j] = parent_rot @ local_rot
            pos[:, j] = pos[:, joint.parent] + np.einsum("tij,tj->ti", parent_rot, translation)
    names = [j.name for j in joints]
    meta = {"format": "bvh", "channels": int(data.shape[1]), "dropped_rest_pose_frame": rest,
            REST_ROTATION: np.eye(3).tolist()}  # fmt: skip
    return MarkerSet(fps, names, pos, rot, str(path), meta).to_world(unit, up_axis)
