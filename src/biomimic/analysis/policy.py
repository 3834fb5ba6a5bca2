"""Load a trained run for evaluation: its task (with overrides) and its deterministic policy."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from biomimic.errors import CheckpointError
from biomimic.learn.groups import saved_groups
from biomimic.learn.ppo import PPO
from biomimic.learn.train import TrainConfig, load_run_config
from biomimic.runs import load_checkpoint
from biomimic.tasks.imitation import ImitationTask
from biomimic.tasks.observations import checkpoint_layout
from biomimic.tasks.registry import make_task


def load_policy(
    run_dir: Path, num_envs: int, episode_steps: int, seed: int, checkpoint: str = "latest.pt", **task_overrides
) -> tuple[TrainConfig, ImitationTask, dict[str, PPO]]:
    """A run's task and each agent's policy (in evaluation mode). `task_overrides`:
    ImitationConfig fields to evaluate under other conditions than trained (e.g. another
    terrain, no tracking terminations)."""
    cfg = load_run_config(run_dir)
    overrides = {"num_envs": num_envs, "max_episode_steps": episode_steps, "seed": seed, **task_overrides}
    cfg.task = dataclasses.replace(cfg.task, **overrides)
    state = load_checkpoint(run_dir, checkpoint)
    task = make_task(cfg.task)
    policies = {}
    for agent, saved in saved_groups(state, task.agents).items():
        layout = task.obs_layouts[agent]
        trained_on = checkpoint_layout(saved, layout)
        if trained_on != layout:
            raise CheckpointError(
                f"{run_dir}: its policy of {agent} reads the observation terms {trained_on.to_json()}, the task "
                f"builds {layout.to_json()}"
            )
        ppo = PPO(layout.size, task.act_dims[agent], cfg.ppo, device=task.device)
        ppo.load_state_dict(saved["ppo"])
        ppo.agent.eval()
        policies[agent] = ppo
    torch.set_num_threads(1)  # playback: small tensors beside the physics threads (sim/threads.py)
    return cfg, task, policies
