"""Checkpoints written atomically, so a run killed mid-write still has its last good checkpoint."""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path

import numpy as np
import torch

from biomimic.errors import CheckpointError

LATEST = "latest.pt"


def atomic_torch_save(obj: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def restore_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def save_checkpoint(run_dir: Path, state: dict, step: int, keep: int = 3) -> Path:
    """Write `checkpoints/step_<step>.pt` and point `latest.pt` at the same content."""
    ckpt_dir = run_dir / "checkpoints"
    path = ckpt_dir / f"step_{step:010d}.pt"
    atomic_torch_save(state, path)
    atomic_torch_save(state, ckpt_dir / LATEST)
    for old in sorted(ckpt_dir.glob("step_*.pt"))[:-keep]:
        old.unlink()
    return path


def load_checkpoint(run_dir: Path, name: str = LATEST) -> dict:
    path = Path(run_dir) / "checkpoints" / name
    if not path.is_file():
        raise CheckpointError(f"{run_dir}: no checkpoint {name!r} (has this run written one yet?)")
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise CheckpointError(f"{path}: unreadable checkpoint ({exc})") from exc
