"""Evaluation of an assistive pair policy (AssistMimic's table): success, MPJPE, the recipient's
balance and peak torque, under the trained dynamics, under recipient dynamics it never saw, and
against baselines that take one person's part away.

Every episode starts at the clip's first frame (the recipient seated) with a small random offset
on every joint (`start_noise`), so the deterministic policies meet different episodes.

- success: the clip played to its end with both people within the deviation thresholds, and the
  recipient standing at the end (pelvis at >= 90 % of its reference's last height);
- MPJPE (mm): the sites' mean distance from the reference, relative to each root, over both
  people and every frame they were tracked;
- recipient balance (cm): the standard deviation over an episode of the horizontal distance from
  the recipient's centre of mass to the midpoint of its ankles, averaged over episodes;
- peak recipient torque (N m): the largest joint torque the recipient gave in an episode, averaged;
- ended by supporter / recipient: the episodes that ended early with that person beyond its
  thresholds (both, when both were), which tells which person's tracking the pair loses on.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path

import torch

from biomimic.analysis.playback import play
from biomimic.analysis.policy import load_policy
from biomimic.bodies.humanoid import JOINT_GROUPS
from biomimic.errors import ConfigError
from biomimic.learn.train import load_run_config
from biomimic.tasks.impairment import ALL, Impairment
from biomimic.tasks.recipes.assist import ROLES

STANDING = 0.9  # of the reference's last pelvis height


def _scaled(imp: Impairment, mass: float = 1.0, gain: float = 1.0, hip_torque: float = 1.0) -> Impairment:
    """The trained impairment made heavier, weaker or with weaker hips (factors on top of it)."""
    out = copy.deepcopy(imp)
    out.mass *= mass
    if gain != 1.0:
        groups = set(out.gain) | {ALL}
        out.gain = {g: out.for_group(imp.gain, g, 1.0) * gain for g in groups}
    if hip_torque != 1.0:
        own = out.for_group(imp.torque_limit, "hips", JOINT_GROUPS["hips"].torque)
        out.torque_limit = {**out.torque_limit, "hips": own * hip_torque}
    return out


def conditions(trained: Impairment, robustness: bool = True, baselines: bool = True) -> dict[str, dict]:
    """Name -> task overrides of each evaluated condition."""
    out = {"trained dynamics": {}}
    if robustness:
        out |= {
            "recipient mass x1.2": {"impairment": _scaled(trained, mass=1.2)},
            "recipient mass x1.5": {"impairment": _scaled(trained, mass=1.5)},
            "recipient gains x0.5": {"impairment": _scaled(trained, gain=0.5)},
            "recipient hip torque x0.5": {"impairment": _scaled(trained, hip_torque=0.5)},
        }
    if baselines:
        out |= {
            "replayed recipient": {"recipient_mode": "replay"},
            "passive recipient": {"recipient_mode": "passive"},
            "passive supporter": {"supporter_mode": "passive"},
        }
    return out


def evaluate_condition(
    run_dir: Path, episodes: int, seed: int, checkpoint: str, start_noise: float, sample: bool = False, **overrides
) -> dict:
    """One row of the table: `episodes` from their clip's start under the task `overrides`,
    episode i playing clip i mod K (each clip's figures also apart, in `per_clip`)."""
    overrides = {"start_noise": start_noise, "psi_share": 0.0, **overrides}
    _, task, policies = load_policy(run_dir, episodes, 10**6, seed, checkpoint, **overrides)
    n, rec = episodes, task.roles["recipient"]
    clips = torch.arange(n) % task.num_clips
    every = torch.arange(task.num_clips)
    final_height = rec.ref.at(rec.ref.lengths - 1, every, ("qpos",)).root_height[clips]
    alive, frames = torch.ones(n, dtype=torch.bool), torch.zeros(n)
    sway, sway_sq, peak = torch.zeros(n), torch.zeros(n), torch.zeros(n)
    errors = {k: torch.zeros(n) for k in ("mpjpe_mm", "supporter_site_error_cm", "recipient_site_error_cm")}
    success = torch.zeros(n, dtype=torch.bool)
    ended_by = {r: torch.zeros(n, dtype=torch.bool) for r in ROLES}  # beyond its thresholds when the episode ended
    obs = task.reset(starts=torch.zeros(n, dtype=torch.long), clips=clips)
    for step in play(task, policies, obs, 10**6, sample=sample):
        r, e = step.result, step.result.metrics
        live = alive.float()
        for k in errors:
            errors[k] += live * e[k]
        offset = e["recipient_com_offset_cm"]
        sway, sway_sq = sway + live * offset, sway_sq + live * offset.square()
        peak = torch.where(alive, torch.maximum(peak, e["recipient_peak_torque"]), peak)
        frames += live
        standing = e["recipient_root_height"] >= STANDING * final_height
        success |= alive & r.truncated & standing
        for role in ROLES:
            ended_by[role] |= alive & r.terminated & (e[f"{role}_deviated"] > 0)
        alive &= ~(r.terminated | r.truncated)
        if not alive.any():
            break
    count = frames.clamp_min(1)
    std = (sway_sq / count - (sway / count).square()).clamp_min(0).sqrt()
    mpjpe = errors["mpjpe_mm"] / count
    per_clip = {
        name: {"episodes": int(mine.sum()), "success_rate": float(success[mine].float().mean()),
               "mpjpe_mm": float(mpjpe[mine].mean()), "clip_steps": int(task.lengths[c])}
        for c, name in enumerate(task.clip_names)
        if (mine := clips == c).any()
    }  # fmt: skip
    return {
        "success_rate": float(success.float().mean()),
        "mpjpe_mm": float(mpjpe.mean()),
        **{f"{r}_mpjpe_mm": float(10 * (errors[f"{r}_site_error_cm"] / count).mean()) for r in ROLES},
        "recipient_balance_std_cm": float(std.mean()),
        "recipient_peak_torque_nm": float(peak.mean()),
        **{f"ended_by_{r}": float(ended_by[r].float().mean()) for r in ROLES},
        "episode_length_mean": float(frames.mean()),
        "clip_steps": int(task.lengths[clips].max()),  # the longest clip's
        "per_clip": per_clip,
    }


def evaluate_pair(
    run_dir: Path,
    episodes: int = 100,
    seed: int = 1234,
    checkpoint: str = "latest.pt",
    start_noise: float = 0.02,
    robustness: bool = True,
    baselines: bool = True,
    sample_actions: bool = False,
    motion: str | None = None,
    only: Sequence[str] = (),
) -> dict:
    """The evaluation table of a pair run: one row per condition (`conditions`, or those named
    in `only`); the policies' mean actions, or with `sample_actions` actions drawn as in
    training. `motion`: other pair clips than the run trained on (a pair file or a folder of
    them: a specialist on every clip a generalist covers)."""
    cfg = load_run_config(Path(run_dir)).task
    every = conditions(cfg.impairment, robustness, baselines)
    unknown = [name for name in only if name not in every]
    if unknown:
        raise ConfigError(f"no evaluation conditions named {unknown}; conditions: {', '.join(every)}")
    other = {} if motion is None else {"motion": motion}
    rows = {
        name: evaluate_condition(
            Path(run_dir), episodes, seed, checkpoint, start_noise, sample_actions, **other, **overrides
        )
        for name, overrides in every.items()
        if not only or name in only
    }
    return {"run": str(run_dir), "checkpoint": checkpoint, "episodes": episodes, "start_noise_rad": start_noise,
            "motion": motion or cfg.motion, "actions": "sampled" if sample_actions else "mean",
            "conditions": rows}  # fmt: skip


def table(result: dict) -> str:
    """The conditions as a Markdown table."""
    lines = [
        "| condition | success | MPJPE (mm) | recipient balance std (cm) | peak recipient torque (N m) "
        "| ended by supporter / recipient |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in result["conditions"].items():
        ended = " / ".join(f"{100 * r.get(f'ended_by_{role}', float('nan')):.0f} %" for role in ROLES)
        lines.append(
            f"| {name} | {100 * r['success_rate']:.0f} % | {r['mpjpe_mm']:.0f} | {r['recipient_balance_std_cm']:.1f} "
            f"| {r['recipient_peak_torque_nm']:.0f} | {ended} |"
        )
    return "\n".join(lines)
