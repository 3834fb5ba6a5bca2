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
    whole_clips: bool = False,
    motion: str | None = None,
    split: str | None = None,
    start_noise: float = 0.0,
) -> dict:
    """One episode per environment, each from a random phase of the reference, or with
    `whole_clips` environment i plays clip i % K from its first frame (PHC's protocol).

    success rate: episodes that track their horizon without an early termination, the horizon
    being `episode_steps` or, where the clip ends sooner, the clip's end ("10 s or the whole
    clip"); frame coverage: mean fraction of its horizon an episode tracked before failing.
    Errors are averaged over the frames each episode was alive. `motion`, `split`: other clips
    than the run trained on (held-out ones: a file, a library, several joined by commas).
    `start_noise` (rad, on every hinge at the start): with whole clips, several episodes per clip
    that differ (without it a clip's episodes are one deterministic episode repeated).
    """
    other = {k: v for k, v in (("motion", motion), ("split", split)) if v is not None}
    _, task, policies = load_policy(
        Path(run_dir), num_envs, episode_steps, seed, checkpoint, start_noise=start_noise, **other
    )
    if whole_clips:
        clips = torch.arange(num_envs) % len(task.clip_names)
        obs = task.reset(starts=torch.zeros(num_envs, dtype=torch.long), clips=clips)
    else:
        obs = task.reset()
    clip = task.clip.clone()
    horizon = task.steps_left_in_clip().clamp(1, episode_steps).float()
    alive, failed = torch.ones(num_envs, dtype=torch.bool), torch.zeros(num_envs, dtype=torch.bool)
    length = torch.zeros(num_envs)
    sums: dict[str, torch.Tensor] = {}
    for step in play(task, policies, obs, episode_steps, progress, "eval"):
        for key, value in step.result.metrics.items():
            value = torch.where(alive, torch.nan_to_num(value), torch.zeros_like(value))
            sums[key] = sums.get(key, torch.zeros(num_envs)) + value
        length += alive.float()
        failed |= alive & step.result.terminated
        alive &= ~(step.result.terminated | step.result.truncated)
        if not alive.any():
            break
    succeeded = ~failed & (length >= horizon)
    per_episode = {k: v / length.clamp_min(1) for k, v in sums.items()}
    per_frame = {k: float(v.mean()) for k, v in per_episode.items()}
    per_clip = {
        name: {
            "episodes": int(mine.sum()),
            "success_rate": float(succeeded[mine].float().mean()),
            "frame_coverage": float((length[mine] / horizon[mine]).mean()),
            "mpjpe_mm": float(10 * per_episode["site_error_cm"][mine].mean()),
        }
        for c, name in enumerate(task.clip_names)
        if (mine := clip == c).any()
    }
    return {
        "run": str(run_dir),
        "checkpoint": checkpoint,
        "episodes": num_envs,
        "episode_steps": episode_steps,
        "starts": "whole clips" if whole_clips else "random phases",
        "start_noise_rad": start_noise,
        "motion": task.cfg.motion,
        "split": task.cfg.split,
        "success_rate": float(succeeded.float().mean()),
        "frame_coverage": float((length / horizon).mean()),
        "episode_length_mean": float(length.mean()),
        "joint_angle_error_deg": per_frame["joint_error_deg"],
        "joint_velocity_error_deg_s": per_frame["joint_velocity_error_deg_s"],
        "relative_site_error_cm": per_frame["site_error_cm"],
        "mpjpe_mm": 10 * per_frame["site_error_cm"],  # the same: PHC's root-relative MPJPE over the mimic sites
        "root_error_cm": per_frame["root_error_cm"],
        **({"mean_muscle_activation": per_frame["muscle_activation"]} if "muscle_activation" in per_frame else {}),
        "per_clip": per_clip,
    }


def write_eval(result: dict, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    return out
