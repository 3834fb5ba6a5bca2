"""C3D marker files (via `ezc3d`) to marker trajectories.

Units come from the file's `POINT:UNITS` parameter (gait labs write millimetres), the rate from
`POINT:RATE`. A marker the system lost in a frame (negative residual, or NaN) becomes NaN, and
`MarkerSet.combine` fills short gaps when markers are mapped onto sites.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.markers import MarkerSet, unit_scale


def _parameter(c, group: str, name: str, default=None):
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        return default


def load_c3d(path: str | os.PathLike, up_axis: str = "z", unit: str | None = None) -> MarkerSet:
    """All labelled markers. `unit` overrides the file's POINT:UNITS when that is missing or wrong."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such C3D file")
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises plain RuntimeError/IOError for anything it cannot parse
        raise MotionFormatError(f"{path}: not a readable C3D file ({exc})") from exc
    labels = [str(s).strip() for s in (_parameter(c, "POINT", "LABELS") or [])]
    points = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, M, T)
    if points.ndim != 3 or points.shape[1] == 0 or points.shape[2] < 2:
        raise MotionFormatError(f"{path}: the file holds no marker trajectories (points {points.shape})")
    if len(labels) != points.shape[1]:
        raise MotionFormatError(f"{path}: POINT:LABELS names {len(labels)} markers, the data has {points.shape[1]}")
    rate = _parameter(c, "POINT", "RATE")
    fps = float(np.ravel(rate)[0]) if rate is not None and np.size(rate) else float(c["header"]["points"]["frame_rate"])
    file_unit = _parameter(c, "POINT", "UNITS")
    unit = unit or (str(file_unit[0]).strip() if file_unit else None)
    if not unit:
        raise MotionFormatError(f"{path}: no POINT:UNITS parameter; state the unit (e.g. unit='mm')")
    unit_scale(unit)  # an unknown unit fails here, naming it
    pos = points[:3].transpose(2, 1, 0).copy()  # (T, M, 3)
    residuals = c["data"].get("meta_points", {}).get("residuals")
    if residuals is not None and np.shape(residuals)[1:] == (points.shape[1], points.shape[2]):
        pos[np.asarray(residuals)[0].T < 0] = np.nan
    meta = {"format": "c3d", "markers": len(labels), "file_unit": unit}
    return MarkerSet(fps, labels, pos, None, str(path), meta).to_world(unit, up_axis)
