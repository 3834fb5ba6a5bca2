"""Acclaim ASF/AMC, the CMU motion-capture database's native format: an ASF skeleton (bones
with a rest direction, length, local axes and degrees of freedom) and an AMC motion (per frame,
each bone's DOF values). Written here because no maintained Python package reads it.

Conventions (the Acclaim format as the CMU data uses it): a bone's rotation is
`R = R_parent C M C^-1`, with `C` its ASF `axis` (Euler angles, degrees, composed in the axis
string's order, the first applied first) and `M` its AMC values composed in its `dof` order
the same way; its end lies `length` along `R direction` from its parent's end (`direction`: a world-frame
unit vector at rest). The root takes `order`'s translation and rotation channels.
Lengths are in the ASF's `:units length` multiplier of inches (CMU: 0.45, so one unit is
0.0254 / 0.45 = 0.056444 m); the lab frame is y up. Two people captured together (CMU subjects
22 and 23, "B sits; A pulls up B") are two AMC files on one clock in one lab frame: load each
with its own skeleton.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.kinematics import axis_rotation
from biomimic.motion.markers import MarkerSet

INCH_M = 0.0254
AXES = "XYZ"
MAX_BONES = 500


@dataclass
class Bone:
    name: str
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.eye(3))  # C
    dof: tuple[str, ...] = ()
    parent: str | None = None


@dataclass
class Skeleton:
    bones: dict[str, Bone]  # in an order where parents come first ('root' first)
    length_unit_m: float
    angles_in_degrees: bool
    root_order: tuple[str, ...]


def _compose(order: str, angles: np.ndarray) -> np.ndarray:
    """Rotations (T, 3, 3) from Euler angles (T, k) in radians, the first listed applied first."""
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for k, axis in enumerate(order):
        out = axis_rotation(AXES.index(axis), angles[..., k]) @ out
    return out


class _Lines:
    """Tokenized lines of a file, with errors that name the file and the line."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = [(n + 1, line.split()) for n, line in enumerate(text.splitlines())]
        self.lines = [(n, tok) for n, tok in self.lines if tok and not tok[0].startswith("#")]
        self.i = 0

    def error(self, message: str, line: int | None = None) -> MotionFormatError:
        where = f" line {line}" if line else ""
        return MotionFormatError(f"{self.path}{where}: {message}")

    def numbers(self, tokens: list[str], count: int, what: str, line: int) -> np.ndarray:
        try:
            values = np.array([float(t) for t in tokens], dtype=np.float64)
        except ValueError:
            raise self.error(f"{what} must be numbers, got {' '.join(tokens)!r}", line) from None
        if len(values) != count or not np.isfinite(values).all() or np.abs(values).max(initial=0) > 1e6:
            raise self.error(f"{what} needs {count} finite numbers, got {' '.join(tokens)!r}", line)
        return values


@guarded_loader
def parse_asf(path: str | os.PathLike) -> Skeleton:
    path = Path(path)
    text = _read(path, "ASF")
    src = _Lines(path, text)
    length_mult, degrees, root_order = 1.0, True, ("TX", "TY", "TZ", "RX", "RY", "RZ")
    bones: dict[str, Bone] = {"root": Bone("root")}
    section, bone, hierarchy = None, None, []
    root_axis = "XYZ"
    for line, tok in src.lines:
        key = tok[0].lower()
        if key.startswith(":"):
            section = key
            continue
        if section == ":units":
            if key == "length":
                length_mult = float(src.numbers(tok[1:], 1, "units length", line)[0])
                if length_mult <= 0:
                    raise src.error(f"units length must be positive, got {length_mult}", line)
            elif key == "angle":
                if len(tok) != 2 or tok[1].lower() not in ("deg", "rad"):
                    raise src.error(f"units angle must be 'deg' or 'rad', got {' '.join(tok[1:])!r}", line)
                degrees = tok[1].lower() == "deg"
        elif section == ":root":
            if key == "order":
                root_order = tuple(t.upper() for t in tok[1:])
                if not root_order or any(t not in ("TX", "TY", "TZ", "RX", "RY", "RZ") for t in root_order):
                    raise src.error(f"root order lists TX..RZ channels, got {' '.join(tok[1:])!r}", line)
            elif key == "axis":
                root_axis = tok[1].upper() if len(tok) == 2 else ""
                if sorted(root_axis) != list(AXES):
                    raise src.error(f"root axis must be an order of XYZ, got {' '.join(tok[1:])!r}", line)
        elif section == ":bonedata":
            if key == "begin":
                bone = Bone("")
            elif key == "end":
                if bone is None or not bone.name:
                    raise src.error("a bone ends without a name", line)
                if bone.name in bones:
                    raise src.error(f"bone {bone.name!r} is defined twice", line)
                if len(bones) > MAX_BONES:
                    raise src.error(f"more than {MAX_BONES} bones", line)
                bones[bone.name] = bone
                bone = None
            elif bone is None:
                raise src.error(f"{tok[0]!r} outside a bone's begin/end", line)
            elif key == "name":
                bone.name = tok[1] if len(tok) == 2 else ""
            elif key == "direction":
                bone.direction = src.numbers(tok[1:], 3, f"bone {bone.name!r} direction", line)
                norm = np.linalg.norm(bone.direction)
                if not 0.5 < norm < 2.0:  # a unit vector, as written to a few digits
                    raise src.error(f"bone {bone.name!r} direction must be a unit vector, got {tok[1:]}", line)
                bone.direction = bone.direction / norm
            elif key == "length":
                bone.length = float(src.numbers(tok[1:], 1, f"bone {bone.name!r} length", line)[0])
                if bone.length < 0:
                    raise src.error(f"bone {bone.name!r} length must be >= 0, got {bone.length}", line)
            elif key == "axis":
                order = tok[4].upper() if len(tok) == 5 else ""
                if sorted(order) != list(AXES):
                    raise src.error(f"bone {bone.name!r} axis needs three angles and an order of XYZ", line)
                angles = src.numbers(tok[1:4], 3, f"bone {bone.name!r} axis", line)
                bone.axis = _compose(order, np.deg2rad(angles) if degrees else angles)
            elif key == "dof":
                bone.dof = tuple(t.lower() for t in tok[1:])
                if any(d not in ("rx", "ry", "rz", "tx", "ty", "tz", "l") for d in bone.dof):
                    raise src.error(f"bone {bone.name!r} dof must be among rx ry rz tx ty tz l, got {tok[1:]}", line)
        elif section == ":hierarchy" and key not in ("begin", "end"):
            hierarchy.append((line, tok))
    if bone is not None:
        raise src.error("the last bone has no 'end'")
    if len(bones) == 1:
        raise src.error("no bones (a :bonedata section with begin/end blocks)")
    for line, (parent, *children) in hierarchy:
        if parent not in bones:
            raise src.error(f"hierarchy names an unknown bone {parent!r}", line)
        for child in children:
            if child not in bones:
                raise src.error(f"hierarchy names an unknown bone {child!r}", line)
            if bones[child].parent is not None or child == "root":
                raise src.error(f"bone {child!r} has two parents", line)
            bones[child].parent = parent
    ordered = _parents_first(bones, src)
    del root_axis  # the root's axis is the identity in every CMU file; its rotation uses `order`
    return Skeleton(ordered, INCH_M / length_mult, degrees, root_order)


def _parents_first(bones: dict[str, Bone], src: _Lines) -> dict[str, Bone]:
    orphans = [n for n, b in bones.items() if n != "root" and b.parent is None]
    if orphans:
        raise src.error(f"bones not in the hierarchy: {', '.join(orphans[:5])}")
    out: dict[str, Bone] = {"root": bones["root"]}
    while len(out) < len(bones):
        ready = [n for n, b in bones.items() if n not in out and b.parent in out]
        if not ready:
            raise src.error("the hierarchy has a cycle")
        out.update((n, bones[n]) for n in ready)
    return out


@guarded_loader
def parse_amc(path: str | os.PathLike, skeleton: Skeleton) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(root channels (T, len(order)), {bone: (T, len(dof)) values}); absent bones hold 0."""
    path = Path(path)
    src = _Lines(path, _read(path, "AMC"))
    frames: list[dict[str, np.ndarray]] = []
    for line, tok in src.lines:
        if tok[0].startswith(":"):
            continue
        if len(tok) == 1 and re.fullmatch(r"\d+", tok[0]):
            if int(tok[0]) != len(frames) + 1:
                raise src.error(f"frame {tok[0]} follows frame {len(frames)}", line)
            frames.append({})
            continue
        if not frames:
            raise src.error(f"bone values before the first frame number: {tok[0]!r}", line)
        name = tok[0]
        if name == "root":
            count = len(skeleton.root_order)
        elif name in skeleton.bones:
            count = len(skeleton.bones[name].dof)
        else:
            raise src.error(f"frame {len(frames)}: bone {name!r} is not in the skeleton", line)
        frames[-1][name] = src.numbers(tok[1:], count, f"frame {len(frames)}: bone {name!r}", line)
    if len(frames) < 2:
        raise src.error(f"needs at least 2 frames, has {len(frames)}")
    missing = [k + 1 for k, f in enumerate(frames) if "root" not in f]
    if missing:
        raise src.error(f"frame {missing[0]} has no root values")
    root = np.stack([f["root"] for f in frames])
    values = {
        name: np.stack([f.get(name, np.zeros(len(b.dof))) for f in frames])
        for name, b in skeleton.bones.items()
        if name != "root"
    }
    return root, values


@guarded_loader
def load_asf_amc(asf: str | os.PathLike, amc: str | os.PathLike, fps: float = 120.0) -> MarkerSet:
    """World positions and orientations of the root and every bone's end (metres, z up)."""
    skeleton = parse_asf(asf)
    root, values = parse_amc(amc, skeleton)
    angle = np.deg2rad if skeleton.angles_in_degrees else (lambda a: a)
    T = root.shape[0]
    order = skeleton.root_order
    translation = np.zeros((T, 3))
    rot_axes, rot_values = "", []
    for k, channel in enumerate(order):
        if channel[0] == "T":
            translation[:, AXES.index(channel[1])] = root[:, k]
        else:
            rot_axes += channel[1]
            rot_values.append(angle(root[:, k]))
    rotation = {
        "root": _compose(rot_axes, np.stack(rot_values, axis=-1)) if rot_axes else np.tile(np.eye(3), (T, 1, 1))
    }
    position = {"root": translation}
    for name, bone in skeleton.bones.items():
        if name == "root":
            continue
        dofs = [d for d in bone.dof if d.startswith("r")]
        cols = [k for k, d in enumerate(bone.dof) if d.startswith("r")]
        m = _compose("".join(d[1].upper() for d in dofs), angle(values[name][:, cols])) if dofs else np.eye(3)
        c = bone.axis
        rotation[name] = rotation[bone.parent] @ c @ m @ c.T
        # The bone's end: `length` along its rest direction (world frame), carried by its rotation.
        position[name] = position[bone.parent] + bone.length * np.einsum("tij,j->ti", rotation[name], bone.direction)
    names = list(skeleton.bones)
    pos = np.stack([position[n] for n in names], axis=1)
    rot = np.stack([rotation[n] for n in names], axis=1)
    meta = {"format": "asf/amc", "skeleton": str(asf)}
    return MarkerSet(fps, names, pos * skeleton.length_unit_m, rot, str(amc), meta).to_world("m", "y")


def _read(path: Path, kind: str) -> str:
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such {kind} file")
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MotionFormatError(f"{path}: not a text {kind} file ({exc})") from exc


def skeleton_for(amc: str | os.PathLike) -> Path:
    """The ASF beside an AMC: the same name (`walk.asf`), or the CMU subject's (`22.asf` for
    `22_01.amc`)."""
    amc = Path(amc)
    for candidate in (amc.with_suffix(".asf"), amc.with_name(amc.stem.split("_")[0] + ".asf")):
        if candidate.is_file():
            return candidate
    raise MotionFormatError(f"{amc}: no skeleton beside it ({amc.stem}.asf or {amc.stem.split('_')[0]}.asf)")
