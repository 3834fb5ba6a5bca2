"""Tasks: observations, rewards and terminations as terms over batched simulator tensors
(`tasks/terms.py`), listed by recipes (`tasks/recipes/`); resets and episodes in the task."""

from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.imitation import ImitationTask
from biomimic.tasks.recipes import GaitConfig
from biomimic.tasks.registry import make_task

__all__ = ["GaitConfig", "ImitationConfig", "ImitationTask", "make_task"]
