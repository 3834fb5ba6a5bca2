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


def widen_inputs(ppo_state: dict, obs_dim: int) -> dict:
    """A policy state that takes `obs_dim` observations, from one trained on the first of them.

    Used to fine-tune a policy on a task that appends inputs to the observation it was trained
    on (the gait task's phase after the imitation task's observation): the new input columns
    of the first actor and critic layers start at zero and their normaliser at mean 0, variance
    1, so the widened policy acts exactly as the old one until training gives the new inputs
    weight. The optimizer's moments, shaped for the old inputs, are dropped.
    """
    agent = dict(ppo_state["agent"])
    old = ppo_state["normalizer"]["mean"].shape[0]
    if obs_dim < old:
        raise CheckpointError(f"cannot narrow a policy from {old} to {obs_dim} observations")
    extra = obs_dim - old
    for key, w in agent.items():
        if key.endswith("inp.0.weight"):
            agent[key] = torch.cat([w, w.new_zeros(w.shape[0], extra)], dim=1)
    norm = dict(ppo_state["normalizer"])
    norm["mean"] = torch.cat([norm["mean"], norm["mean"].new_zeros(extra)])
    norm["var"] = torch.cat([norm["var"], norm["var"].new_ones(extra)])
    state = {k: v for k, v in ppo_state.items() if k != "optimizer"}
    return {**state, "agent": agent, "normalizer": norm}
