"""Which task class a config asks for: the one place that knows every task, so no task module
imports another to build it."""

from __future__ import annotations

import numpy as np
import torch

from biomimic.tasks.gait import GaitTask
from biomimic.tasks.imitation import ImitationConfig, ImitationTask


def make_task(cfg: ImitationConfig) -> ImitationTask:
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    if cfg.gait.recipe != "none":
        return GaitTask(cfg)
    return ImitationTask(cfg)
