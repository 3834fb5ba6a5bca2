"""OpenSim TRC marker files (tab-separated text): a header of rate, units and marker count, a
row of marker names over X/Y/Z columns, then one row per frame (`Frame#`, `Time`, x y z per
marker; a lost marker's three fields empty or NaN). OpenSim's world is y up; the units are the
file's (`Units`: mm or m)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.markers import MarkerSet


def _number(text: str, path: Path, line: int, field: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise MotionFormatError(f"{path}: line {line}: {field} must be a number, got {text!r}") from None


@guarded_loader
def load_trc(path: str | os.PathLike, up_axis: str = "y", unit: str | None = None) -> MarkerSet:
    """A TRC file's markers in metres, z up (`unit` overrides the file's `Units`)."""
    path = Path(path)
    lines = path.read_text(errors="replace").splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise MotionFormatError(f"{path}: not a TRC file (its first line must start with 'PathFileType')")
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    header = dict(zip([k.strip() for k in keys], [v.strip() for v in values], strict=False))
    for key in ("DataRate", "NumMarkers", "Units"):
        if key not in header:
            raise MotionFormatError(f"{path}: line 2: the header lacks {key!r} (has {', '.join(header)})")
    rate = _number(header["DataRate"], path, 3, "DataRate")
    count = int(_number(header["NumMarkers"], path, 3, "NumMarkers"))
    labels = lines[3].split("\t")
    if len(labels) < 2 or labels[0].strip() != "Frame#" or labels[1].strip() != "Time":
        raise MotionFormatError(f"{path}: line 4 must start with 'Frame#' and 'Time'")
    names = [n.strip() for n in labels[2::3] if n.strip()]
    if len(names) != count:
        raise MotionFormatError(f"{path}: line 4 names {len(names)} markers, the header says NumMarkers {count}")
    rows = []
    for number, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        fields = line.split("\t")
        if len(fields) < 2 + 3 * count:  # trailing lost markers may drop their tabs
            fields += [""] * (2 + 3 * count - len(fields))
        rows.append(
            [np.nan if not f.strip() else _number(f, path, number, "a coordinate") for f in fields[2 : 2 + 3 * count]]
        )
    if len(rows) < 2:
        raise MotionFormatError(f"{path}: needs at least 2 frames, has {len(rows)}")
    positions = np.asarray(rows, dtype=np.float64).reshape(len(rows), count, 3)
    return MarkerSet(rate, names, positions, None, str(path), {"format": "trc"}).to_world(
        unit or header["Units"], up_axis
    )
