"""Building a task from its config, in one place: the scene, the simulator from the backend
factory, then the task class the config asks for, so no task module imports another and no
task constructs its simulator."""

from __future__ import annotations

import numpy as np
import torch

from biomimic.bodies import load_body
from biomimic.sim.factory import make_simulator
from biomimic.tasks.gait import GaitTask
from biomimic.tasks.imitation import ImitationConfig, ImitationTask, check_imitation_config, terrain_floor


def make_task(cfg: ImitationConfig) -> ImitationTask:
    check_imitation_config(cfg)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    body = load_body(cfg.body, terrain_floor(cfg.terrain, cfg.terrain_height, cfg.terrain_seed, cfg.terrain_slope))
    sim = make_simulator(
        cfg.backend,
        body.model,
        cfg.num_envs,
        body.control_substeps,
        body.mimic_site_ids,
        body.foot_sensor_adr,
        nthread=cfg.nthread,
        device=cfg.device,
    )
    task = GaitTask if cfg.gait.recipe != "none" else ImitationTask
    return task(cfg, body, sim)
