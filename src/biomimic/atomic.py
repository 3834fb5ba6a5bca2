"""Atomic file writes: a reader (or a process killed mid-write) sees the old file or the new
one, never a torn one, and a failed write leaves no temporary file behind."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from biomimic.faults import crash_point

TEMP_SUFFIX = ".tmp"


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", crash_label: str = "") -> Iterator:
    """A file to write `path`'s new content into; it replaces `path` when the block ends.
    `crash_label` names the crash points before and after the replace (see `faults`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"newline": ""})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        if crash_label:
            crash_point(f"{crash_label}_tmp")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if crash_label:
        crash_point(f"{crash_label}_written")


def write_atomic(path: str | os.PathLike, text: str, crash_label: str = "") -> None:
    with atomic_open(path, crash_label=crash_label) as f:
        f.write(text)


def remove_temp_files(folder: Path) -> list[Path]:
    """Delete the temporary files a killed writer left in `folder` (not in its subfolders)."""
    stale = [p for p in Path(folder).glob(f"*{TEMP_SUFFIX}") if p.is_file()]  # dot files too
    for p in stale:
        p.unlink(missing_ok=True)
    return stale
