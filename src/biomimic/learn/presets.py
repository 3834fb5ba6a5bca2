"""Training recipes a user runs with one command (`biomimic train-gait PRESET`).

- `walk-level`: `legs22` on level ground, the gait task's `tracking` recipe (MuscleMimic tracking
  reward plus a forward-velocity goal, fall termination, gait-phase input) and PPO's
  mirror-symmetry loss.
- `walk-rough`: the same task on rough ground, curriculum 0.02 -> 0.04 -> 0.06 m, fine-tuned
  from a `walk-level` run (`--init-from`), as the thesis transferred its level policy, but
  trained on the terrain instead of only tested on it.

Either takes `--recipe thesis` for the thesis' own formulation.
"""

from __future__ import annotations

from biomimic.errors import ConfigError
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig
from biomimic.tasks.imitation import GaitOptions, ImitationConfig

PRESETS = ("walk-level", "walk-rough")


def preset(name: str, recipe: str = "tracking") -> TrainConfig:
    gait = GaitOptions(recipe=recipe)
    # The tracking recipe adds the mirror-symmetry loss; the thesis had none (and its observation
    # layout has no mirror map yet).
    symmetry = 1.0 if recipe == "tracking" else 0.0
    if name == "walk-level":
        task = ImitationConfig(body="legs22", motion="walk", gait=gait)
        return TrainConfig(task=task, ppo=PPOConfig(total_steps=12_000_000, symmetry_coef=symmetry))
    if name == "walk-rough":
        task = ImitationConfig(body="legs22", motion="walk", gait=gait, terrain="rough")
        ppo = PPOConfig(total_steps=6_000_000, symmetry_coef=symmetry)
        return TrainConfig(task=task, ppo=ppo, terrain_curriculum=(0.02, 0.04, 0.06))
    raise ConfigError(f"unknown preset {name!r}; presets: {', '.join(PRESETS)}")
