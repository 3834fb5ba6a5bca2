"""Building a task from its config, in one place: the scene, the simulator from the backend
factory, then the task over them with its recipe's terms, so no task constructs its simulator."""

from __future__ import annotations

import numpy as np
import torch

from biomimic.bodies import body_info, load_body
from biomimic.errors import ConfigError
from biomimic.motion.library import load_motions
from biomimic.motion.seat import lay_out
from biomimic.sim.factory import make_simulator
from biomimic.tasks.assist import AssistTask, make_assist_task
from biomimic.tasks.config import ImitationConfig, check_imitation_config, terrain_floor
from biomimic.tasks.imitation import ImitationTask
from biomimic.tasks.recipes import AssistConfig, recipe_config


def make_task(cfg: ImitationConfig) -> ImitationTask | AssistTask:
    """The task a config names: one body tracking its motions, or an assistive pair."""
    cfg = recipe_config(cfg)
    check_imitation_config(cfg)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    if isinstance(cfg, AssistConfig):
        return make_assist_task(cfg)
    body_info(cfg.body)  # an unknown body is named before its motions are looked for
    motions, boxes = lay_out(load_motions(cfg.motion, cfg.body, cfg.split))
    if boxes and cfg.terrain != "level":
        raise ConfigError(f"{cfg.motion}: clips with a seat are laid out on level ground only, not {cfg.terrain!r}")
    floor = terrain_floor(cfg.terrain, cfg.terrain_height, cfg.terrain_seed, cfg.terrain_slope)
    body = load_body(cfg.body, floor, boxes)
    sim = make_simulator(
        cfg.backend,
        body.model,
        cfg.num_envs,
        body.control_substeps,
        body.mimic_site_ids,
        body.foot_sensor_adr,
        nthread=cfg.nthread,
        device=cfg.device,
        solver=cfg.solver,
    )
    return ImitationTask(cfg, body, sim, motions)
