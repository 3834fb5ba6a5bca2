"""Tasks: observations, rewards, terminations and resets over batched simulator tensors."""

from biomimic.tasks.imitation import ImitationConfig, ImitationTask, make_task

__all__ = ["ImitationConfig", "ImitationTask", "make_task"]
