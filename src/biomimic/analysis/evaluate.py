"""Tracking metrics of a trained policy, run deterministically from seeded reference-state starts."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from biomimic.analysis.playback import play
from biomimic.analysis.policy import load_policy


def evaluate(
    run_dir: Path,
    num_envs: int = 16,
    episode_steps: int = 500,
    seed: int = 1234,
    checkpoint: str = "latest.pt",
    progress: bool = True,
) -> dict:
    """One episode per environment, each from a random phase of the reference.

    success rate: episodes that last `episode_steps` without an early termination;
    frame coverage: mean fraction of the `episode_steps` reference frames tracked before failing.
    Errors are averaged over the frames each episode was alive.
    """
    _, task, policies = load_policy(Path(run_dir), num_envs, episode_steps, seed, checkpoint)
    alive = torch.ones(num_envs, dtype=torch.bool)
    length = torch.zeros(num_envs)
    sums: dict[str, torch.Tensor] = {}
    for step in play(task, policies, task.reset(), episode_steps, progress, "eval"):
        for key, value in step.result.metrics.items():
            value = torch.where(alive, torch.nan_to_num(value), torch.zeros_like(value))
            sums[key] = sums.get(key, torch.zeros(num_envs)) + value
        length += alive.float()
        alive &= ~(step.result.terminated | step.result.truncated)
        if not alive.any():
            break
    succeeded = length >= episode_steps
    per_frame = {k: float((v / length.clamp_min(1)).mean()) for k, v in sums.items()}
    return {
        "run": str(run_dir),
        "checkpoint": checkpoint,
        "episodes": num_envs,
        "episode_steps": episode_steps,
        "success_rate": float(succeeded.float().mean()),
        "frame_coverage": float((length / episode_steps).mean()),
        "episode_length_mean": float(length.mean()),
        "joint_angle_error_deg": per_frame["joint_error_deg"],
        "joint_velocity_error_deg_s": per_frame["joint_velocity_error_deg_s"],
        "relative_site_error_cm": per_frame["site_error_cm"],
        "root_error_cm": per_frame["root_error_cm"],
        "mean_muscle_activation": per_frame["muscle_activation"],
    }


def write_eval(result: dict, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    return out
