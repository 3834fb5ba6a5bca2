"""Load a trained run for evaluation: its task (with overrides) and its deterministic policy."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import torch

from biomimic.errors import CheckpointError
from biomimic.learn.ppo import PPO
from biomimic.learn.train import TrainConfig, load_run_config
from biomimic.runs import load_checkpoint
from biomimic.tasks.imitation import ImitationTask
from biomimic.tasks.observations import checkpoint_layout
from biomimic.tasks.registry import make_task


def load_policy(
    run_dir: Path, num_envs: int, episode_steps: int, seed: int, checkpoint: str = "latest.pt", **task_overrides
) -> tuple[TrainConfig, ImitationTask, PPO]:
    """`task_overrides`: ImitationConfig fields to evaluate under other conditions than trained
    (e.g. another terrain, no tracking terminations)."""
    cfg = load_run_config(run_dir)
    overrides = {"num_envs": num_envs, "max_episode_steps": episode_steps, "seed": seed, **task_overrides}
    cfg.task = dataclasses.replace(cfg.task, **overrides)
    state = load_checkpoint(run_dir, checkpoint)
    task = make_task(cfg.task)
    trained_on = checkpoint_layout(state, task.obs_layout)
    if trained_on != task.obs_layout:
        raise CheckpointError(
            f"{run_dir}: its policy reads the observation terms {trained_on.to_json()}, the task builds "
            f"{task.obs_layout.to_json()}"
        )
    ppo = PPO(task.obs_dim, task.act_dim, cfg.ppo)
    ppo.load_state_dict(state["ppo"])
    ppo.agent.eval()
    torch.set_num_threads(cfg.torch_threads or os.cpu_count() or 1)
    return cfg, task, ppo
