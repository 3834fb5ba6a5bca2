"""Training recipes a user runs with one command (`biomimic train-gait PRESET`).

- `walk-level`: `legs22` on level ground, the task's `gait-tracking` recipe (MuscleMimic tracking
  reward plus a forward-velocity goal, a gait-angle term weighting the knee, an effort cost,
  fall termination, gait-phase input), PPO's mirror-symmetry loss and step-correlated
  exploration noise, the reference pulled along with the body
  (`follow_radius`), start phases sampled by failure (`start_segments`), fine-tuned for 14 M
  steps from the shipped `legs22-walk` policy (the foundation's plain tracking run; the phase
  enters as new zero-weight inputs) with its exploration noise capped. `from_scratch` trains it
  from random weights instead, for 14 M steps.
- `walk-rough`: the same task on rough ground, curriculum 0.02 -> 0.04 -> 0.06 m, each episode
  on one of 16 terrains with its own ground friction (0.6-1.2), fine-tuned for 12.5 M steps
  from the shipped `walk-level` policy (or any walk-level run, `--init-from`), as the thesis
  transferred its level policy, but trained on the terrain instead of only tested on it.

The step budgets are those of the shipped policies, which were trained in stages as the options
were added (docs/gait.md, "Results"), not in one run of the preset.

Either takes `--recipe thesis` for the thesis' own formulation; it has its own observations,
so it always starts from random weights.
"""

from __future__ import annotations

import dataclasses

from biomimic.errors import ConfigError
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig
from biomimic.tasks.recipes.gait import GaitConfig, GaitOptions

PRESETS = ("walk-level", "walk-rough")
# The reference is pulled along with the body beyond 0.25 m (less than the 0.4 m root
# termination): a 20 s walk a little slower than the reference stays in the states trained on.
FOLLOW = 0.25
# Start frames in 30 parts (about a fifth of a gait cycle each), each sampled by its own recent
# failure rate: a policy that never flexes its stance knee fails from the starts where the
# reference has it flexed (loading response), and those starts then come up more often.
START_SEGMENTS = 30
# Mean squared activation, weighted 0.25 against the tracking reward (`GaitOptions.effort_weight`):
# without it the fine-tuned policies co-contracted hard (tibialis anterior up to 0.96, iliopsoas 0.83
# mean activation on level ground) and so had no room to activate more on rough ground.
EFFORT = 0.25
# The gait-angle term (`GaitOptions.angle_weight`), its knee errors counted four times
# (`angle_joint_weights`), and exploration noise correlated over about ten control steps
# (`PPOConfig.noise_correlation`), capped for fine-tunes (`max_action_std`). With white noise the
# policies kept the stance knee straight where the reference flexes it 18 deg: yielding at heel
# strike is a change of several muscles over a tenth of a second that white noise, filtered by
# muscle activation, hardly tries; with correlated noise both knees learned the loading-response
# flexion (docs/gait.md, "Results"). From random weights the noise stays uncapped: it is how a
# fresh policy explores.
ANGLES = 0.5
ANGLE_JOINT_WEIGHTS = (1.0, 1.0, 4.0, 1.0)
NOISE_CORRELATION = 0.9
FINE_TUNE_STD = 0.3


def preset(name: str, recipe: str = "tracking", from_scratch: bool = False) -> TrainConfig:
    tracking = recipe == "tracking"
    terms = dict(effort_weight=EFFORT, angle_weight=ANGLES, angle_joint_weights=ANGLE_JOINT_WEIGHTS)
    gait = GaitOptions(**(terms if tracking else {}))
    task_recipe = "gait-tracking" if tracking else recipe
    # The tracking recipe adds the mirror-symmetry loss; the thesis had none (and its observation
    # layout has no mirror map yet).
    symmetry = 1.0 if tracking else 0.0
    scratch = from_scratch or recipe == "thesis"
    std_cap = 0.0 if scratch else FINE_TUNE_STD
    # Correlated noise belongs to the tracking recipe's stages; the thesis' PPO had white noise.
    noise = NOISE_CORRELATION if tracking else 0.0
    level = GaitConfig(
        recipe=task_recipe, body="legs22", motion="walk", gait=gait, follow_radius=FOLLOW, start_segments=START_SEGMENTS
    )
    if name == "walk-level":
        task = level
        ppo = PPOConfig(total_steps=14_000_000, symmetry_coef=symmetry, max_action_std=std_cap, noise_correlation=noise)
        return TrainConfig(task=task, ppo=ppo, init_from="" if scratch else "legs22-walk")
    if name == "walk-rough":
        # Sixteen terrains (seeds 0-15; the gait report walks on seeds from 100) and ground
        # friction 0.6-1.2 around the scene's 1.0: a gait for rough ground, not for one strip of it.
        task = dataclasses.replace(level, terrain="rough", ground_variants=16, friction_range=(0.6, 1.2))
        ppo = PPOConfig(total_steps=12_500_000, symmetry_coef=symmetry, max_action_std=std_cap, noise_correlation=noise)
        start = "" if scratch else "walk-level"
        return TrainConfig(task=task, ppo=ppo, terrain_curriculum=(0.02, 0.04, 0.06), init_from=start)
    raise ConfigError(f"unknown preset {name!r}; presets: {', '.join(PRESETS)}")
