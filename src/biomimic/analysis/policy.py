"""Load a trained run for evaluation: its task (with overrides) and its deterministic policy."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from biomimic.bodies import body_info
from biomimic.learn.groups import load_groups
from biomimic.learn.ppo import PPO
from biomimic.learn.train import TrainConfig, load_run_config
from biomimic.runs import load_checkpoint
from biomimic.tasks.imitation import ImitationTask
from biomimic.tasks.registry import make_task


def load_policy(
    run_dir: Path, num_envs: int, episode_steps: int, seed: int, checkpoint: str = "latest.pt", **task_overrides
) -> tuple[TrainConfig, ImitationTask, dict[str, PPO]]:
    """A run's task and each agent's policy (in evaluation mode). `task_overrides`:
    ImitationConfig fields to evaluate under other conditions than trained (e.g. another
    terrain, no tracking terminations). Episodes start on the reference state (no training start
    noise) unless `start_noise` is among them."""
    cfg = load_run_config(run_dir)
    overrides = {"num_envs": num_envs, "max_episode_steps": episode_steps, "seed": seed, "start_noise": 0.0}
    overrides |= task_overrides
    cfg.task = dataclasses.replace(cfg.task, **overrides)
    state = load_checkpoint(run_dir, checkpoint)
    task = make_task(cfg.task)
    policies = load_groups(state, task, cfg.ppo, str(run_dir))
    torch.set_num_threads(1)  # playback: small tensors beside the physics threads (sim/threads.py)
    return cfg, task, policies


def control_hz(run_dir: Path) -> float:
    """A run's policy rate, from its config alone (100 Hz muscles, 30 Hz PD): episode lengths in
    steps are known before the task is built."""
    return body_info(load_run_config(Path(run_dir)).task.body).control_hz
