"""Recipes: a task's term lists, built for one body and reference. A recipe is picked by name
(`ImitationConfig.recipe`); its config class is the one that lists it in `RECIPES`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import torch

from biomimic.bodies.entity import EntityIndex
from biomimic.errors import ConfigError
from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.recipes.assist import AssistConfig, assist_recipe
from biomimic.tasks.recipes.gait import GaitConfig, gait_tracking_recipe, thesis_recipe
from biomimic.tasks.recipes.tracking import tracking_recipe
from biomimic.tasks.reference import ReferenceTrajectory
from biomimic.tasks.terms import Recipe


@dataclass(frozen=True)
class RecipeSetup:
    """What a recipe is built from: the agent's body and the reference it tracks."""

    body_name: str
    entity: EntityIndex
    free_root: bool
    site_names: list[str]
    foot_sensors: int
    ref: ReferenceTrajectory
    device: torch.device
    role: str = ""  # the agent's role in a pair task ('supporter', 'recipient'); '' alone


RECIPES: dict[str, Callable[[ImitationConfig, RecipeSetup], Recipe]] = {
    "tracking": tracking_recipe,
    "gait-tracking": gait_tracking_recipe,
    "thesis": thesis_recipe,
    "assist": assist_recipe,
}


def recipe_config(cfg: ImitationConfig) -> ImitationConfig:
    """`cfg` as its recipe's config class: a plain `ImitationConfig` naming another class's
    recipe (as `biomimic train --task.recipe assist` makes) keeps the settings it changed from
    the plain defaults and takes that class's defaults for the rest (the pair's motion, its
    thresholds)."""
    if cfg.recipe not in RECIPES:
        raise ConfigError(f"unknown task recipe {cfg.recipe!r}; recipes: {', '.join(RECIPES)}")
    cls = ImitationConfig.config_class({"recipe": cfg.recipe})
    if isinstance(cfg, cls):
        return cfg
    plain, own = ImitationConfig(), {f.name for f in dataclasses.fields(cls)}
    changed = {
        f.name: getattr(cfg, f.name)
        for f in dataclasses.fields(cfg)
        if f.name in own and getattr(cfg, f.name) != getattr(plain, f.name)
    }
    return cls(**changed)


def build_recipe(cfg: ImitationConfig, setup: RecipeSetup) -> Recipe:
    return RECIPES[cfg.recipe](recipe_config(cfg), setup)


__all__ = ["RECIPES", "AssistConfig", "GaitConfig", "RecipeSetup", "build_recipe", "recipe_config"]
