"""Point trajectories from motion capture, in one convention: metres, z up, world frame.

Every loader of a point-based format (SMPL-family joints, BVH joints, C3D markers) returns a
`MarkerSet`; the retargeter maps its points onto a body's mimic sites. Conventions are made
explicit here, once: a source states its length unit and up axis and `to_world` converts.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from biomimic.errors import MotionFormatError

UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}

# Rotation taking a Y-up frame (x right/forward, y up) to Z-up: y -> z, z -> -y (right-handed).
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
UP_AXES = ("z", "y")
MAX_DISTANCE_M = 1e4  # farther from the origin than any capture volume or treadmill walk


def unit_scale(unit: str) -> float:
    try:
        return UNIT_SCALE[unit.strip().lower()]
    except KeyError:
        raise MotionFormatError(f"unknown length unit {unit!r}; known: {', '.join(UNIT_SCALE)}") from None


def up_rotation(up_axis: str) -> np.ndarray:
    """The rotation that takes a source frame with `up_axis` up to BioMimic's z-up world."""
    if up_axis == "z":
        return np.eye(3)
    if up_axis == "y":
        return _Y_UP_TO_Z_UP.copy()
    raise MotionFormatError(f"up axis must be one of {UP_AXES}, got {up_axis!r}")


# Metadata key: the world orientation (3x3) every segment has in the source's rest pose (a BVH's
# zero channels, SMPL's zero pose: upright, standing), where the source's orientations say how a
# segment is posed and not only where it points; `Retargeter.calibrate` reads the pelvis tilt there.
REST_ROTATION = "rest_rotation"


@dataclass
class MarkerSet:
    """Named point trajectories (T, M, 3) in metres, z up, with optional orientations."""

    fps: float
    names: list[str]
    positions: np.ndarray  # (T, M, 3)
    rotations: np.ndarray | None = None  # (T, M, 3, 3) world orientation of each point's segment
    source: str = ""
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise MotionFormatError(f"{self.source or 'markers'}: frame rate must be positive, got {self.fps}")
        if self.positions.ndim != 3 or self.positions.shape[1:] != (len(self.names), 3):
            raise MotionFormatError(
                f"{self.source or 'markers'}: positions must have shape (frames, {len(self.names)}, 3), "
                f"got {self.positions.shape}"
            )
        if len(set(self.names)) != len(self.names):
            dup = sorted({n for n in self.names if self.names.count(n) > 1})
            raise MotionFormatError(f"{self.source or 'markers'}: duplicate point names {dup[:5]}")
        if self.positions.shape[0] < 2:
            raise MotionFormatError(f"{self.source or 'markers'}: needs at least 2 frames")
        if self.rotations is not None and self.rotations.shape != self.positions.shape + (3,):
            raise MotionFormatError(
                f"{self.source or 'markers'}: rotations must have shape {self.positions.shape + (3,)}"
            )
        if np.isinf(self.positions).any():  # NaN is a lost marker, infinity is a broken file
            t, m = np.argwhere(np.isinf(self.positions))[0][:2]
            raise MotionFormatError(f"{self.source or 'markers'}: point {self.names[m]!r} is infinite at frame {t}")
        if self.rotations is not None and not np.isfinite(self.rotations).all():
            raise MotionFormatError(f"{self.source or 'markers'}: rotations have NaN or infinite values")

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])

    def index(self, name: str) -> int:
        if name in self.metadata.get("duplicate_labels", ()):
            copies = [n for n in self.names if n.startswith(f"{name}#")]
            raise MotionFormatError(
                f"{self.source or 'markers'}: several points are labelled {name!r} ({', '.join(copies)}); "
                "name the one to use in --source.site-map"
            )
        try:
            return self.names.index(name)
        except ValueError:
            raise MotionFormatError(
                f"{self.source or 'markers'}: no point named {name!r}; it has {', '.join(self.names[:12])}"
                + (" ..." if len(self.names) > 12 else "")
            ) from None

    def to_world(self, unit: str = "m", up_axis: str = "z") -> MarkerSet:
        """Convert from a source in `unit` with `up_axis` up to metres, z up."""
        R = up_rotation(up_axis)
        pos = unit_scale(unit) * self.positions @ R.T
        far = np.nanmax(np.abs(pos), initial=0.0)
        if far > MAX_DISTANCE_M:
            raise MotionFormatError(
                f"{self.source or 'markers'}: a point lies {far:.3g} m from the origin (read as {unit!r}); "
                f"capture volumes span metres, so the file is damaged or its unit is wrong (--source.unit)"
            )
        rot = None if self.rotations is None else R @ self.rotations
        meta = dict(self.metadata, converted_from={"unit": unit, "up_axis": up_axis})
        if REST_ROTATION in meta:
            meta[REST_ROTATION] = (R @ np.asarray(meta[REST_ROTATION])).tolist()
        return MarkerSet(self.fps, list(self.names), pos, rot, self.source, meta)

    def combine(self, groups: dict[str, list[str]], trim_ends: bool = False) -> MarkerSet:
        """A new set with one point per group: the mean of the group's points present in each
        frame (e.g. a knee joint centre from its lateral and medial markers, or the one of them
        seen). Frames where a point is missing altogether (NaN) are filled by linear
        interpolation; a point missing throughout is an error. `trim_ends`: frames before every
        point has been seen, or after the last that sees them all, are cut off (with a warning
        and `trimmed_frames` in the metadata) instead of holding a point still there."""
        names, pos, rot, seen = [], [], [], []
        for new, members in groups.items():
            idx = [self.index(m) for m in members]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a frame where every member is lost: NaN
                mean = np.nanmean(self.positions[:, idx], axis=1)
            seen.append(np.isfinite(mean).all(axis=1))
            names.append(new)
            pos.append(_fill_gaps(mean, f"{self.source}: {new} ({'+'.join(members)})"))
            if self.rotations is not None:
                rot.append(self.rotations[:, idx[0]])
        rotations = np.stack(rot, axis=1) if rot and len(rot) == len(names) else None
        positions, meta = np.stack(pos, axis=1), dict(self.metadata)
        if trim_ends:
            every = np.logical_and.reduce(seen)
            if not every.any():
                raise MotionFormatError(f"{self.source}: no frame sees every mapped point")
            first, end = int(np.argmax(every)), len(every) - int(np.argmax(every[::-1]))
            if first > 0 or end < len(every):
                lost = [n for n, s in zip(names, seen, strict=True) if not (s[:first].all() and s[end:].all())]
                warnings.warn(
                    f"{self.source}: frames {first}-{end - 1} of {len(every)} kept; before and after them "
                    f"{', '.join(lost)} are not seen",
                    stacklevel=2,
                )
                positions = positions[first:end]
                rotations = None if rotations is None else rotations[first:end]
                meta["trimmed_frames"] = [first, end]
        return MarkerSet(self.fps, names, positions, rotations, self.source, meta)


def _fill_gaps(points: np.ndarray, label: str) -> np.ndarray:
    """Linear interpolation over frames where a (T, 3) trajectory is NaN (an occluded marker)."""
    ok = np.isfinite(points).all(axis=1)
    if ok.all():
        return points
    if not ok.any():
        raise MotionFormatError(f"{label}: point is missing in every frame")
    t = np.arange(len(points))
    return np.stack([np.interp(t, t[ok], points[ok, k]) for k in range(3)], axis=1)
