"""Tasks: observations, rewards, terminations and resets over batched simulator tensors."""

from biomimic.tasks.imitation import ImitationConfig, ImitationTask
from biomimic.tasks.registry import make_task

__all__ = ["ImitationConfig", "ImitationTask", "make_task"]
