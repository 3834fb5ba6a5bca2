"""C3D marker files (via `ezc3d`) to marker trajectories.

Units come from the file's `POINT:UNITS` parameter (gait labs write millimetres), the rate from
`POINT:RATE`. A marker the system lost in a frame (negative residual, or NaN) becomes NaN, and
`MarkerSet.combine` fills short gaps when markers are mapped onto sites.

The C library parses in a child process (`c3d_reader.py`) under a time limit: a damaged file
that would crash or hang it is one clip's `MotionFormatError`, never a dead job.
"""

from __future__ import annotations

import atexit
import json
import os
import select
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.markers import MarkerSet, unit_scale

PARSE_TIMEOUT_S = 60.0
"""How long one file may take to parse before it counts as damaged (large lab files take a few
seconds)."""


class _GuardedParser:
    """One long-lived parser process per caller process, restarted after a crash or a hang."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None

    def _start(self) -> subprocess.Popen:
        script = Path(__file__).with_name("c3d_reader.py")
        self.proc = subprocess.Popen(
            [sys.executable, "-I", str(script), str(os.getpid())],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        return self.proc

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None

    def parse(self, path: Path, timeout: float) -> dict[str, np.ndarray]:
        proc = self.proc if self.proc is not None and self.proc.poll() is None else self._start()
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "c3d.npz"
            try:
                proc.stdin.write(json.dumps([str(path), str(out)]) + "\n")
                proc.stdin.flush()
                ready, _, _ = select.select([proc.stdout], [], [], timeout)
                line = proc.stdout.readline() if ready else None
            except BrokenPipeError:
                line = ""
            if line is None:
                self.stop()
                raise MotionFormatError(f"{path}: the C3D parser did not finish within {timeout:g} s (a damaged file?)")
            if not line:
                code = proc.wait()
                self.proc = None
                raise MotionFormatError(f"{path}: the C3D parser crashed on this file (exit {code}); it is damaged")
            if line.startswith("error"):
                raise MotionFormatError(f"{path}: not a readable C3D file ({line[6:].strip()})")
            with np.load(out, allow_pickle=False) as f:
                return {k: f[k] for k in f.files}


_PARSER = _GuardedParser()
atexit.register(_PARSER.stop)


@guarded_loader
def load_c3d(
    path: str | os.PathLike, up_axis: str = "z", unit: str | None = None, timeout: float = PARSE_TIMEOUT_S
) -> MarkerSet:
    """All labelled markers. `unit` overrides the file's POINT:UNITS when that is missing or wrong."""
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(f"{path}: no such C3D file")
    c = _PARSER.parse(path, timeout)
    labels = [s.strip() for s in c["labels"].tolist()]
    points = c["points"]  # (4, M, T)
    if points.ndim != 3 or points.shape[0] < 3 or points.shape[1] == 0 or points.shape[2] < 2:
        raise MotionFormatError(f"{path}: the file holds no marker trajectories (points {points.shape})")
    if len(labels) != points.shape[1]:
        raise MotionFormatError(f"{path}: POINT:LABELS names {len(labels)} markers, the data has {points.shape[1]}")
    fps = float(c["rate"][0]) if "rate" in c and c["rate"].size else float(c["header_rate"])
    if not (np.isfinite(fps) and 0 < fps <= 100_000):
        raise MotionFormatError(f"{path}: POINT:RATE must be a positive frame rate, got {fps}")
    unit = unit or (c["units"][0].strip() if "units" in c else None)
    if not unit:
        raise MotionFormatError(f"{path}: no POINT:UNITS parameter; state the unit (--source.unit mm)")
    unit_scale(unit)  # an unknown unit fails here, naming it
    duplicated = sorted({name for name in labels if labels.count(name) > 1})
    count: dict[str, int] = {}
    for i, name in enumerate(labels):  # keep the file usable: a site map may not need them
        if name in duplicated:
            count[name] = count.get(name, 0) + 1
            labels[i] = f"{name}#{count[name]}"
    pos = points[:3].transpose(2, 1, 0).copy()  # (T, M, 3)
    residuals = c.get("residuals")
    if residuals is not None and residuals.shape[1:] == (points.shape[1], points.shape[2]):
        pos[residuals[0].T < 0] = np.nan
    meta = {"format": "c3d", "markers": len(labels), "file_unit": unit, "duplicate_labels": duplicated}
    return MarkerSet(fps, labels, pos, None, str(path), meta).to_world(unit, up_axis)
