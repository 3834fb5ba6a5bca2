"""The motion-tracking task's settings, shared by every recipe; a recipe with settings of its own
(the gait study's) extends this class and names itself in `RECIPES`, so a run's config.json is
read back into the class that wrote it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from biomimic.bodies.scene import Floor, RoughTerrain
from biomimic.errors import ConfigError
from biomimic.sim.factory import Backend, SolverConfig, check_device
from biomimic.tasks.actions import check_action_mode


@dataclass
class RewardWeights:
    """Weights of the tracking reward's terms. Defaults: the public MuscleMimic configuration."""

    qpos: float = 0.1
    qvel: float = 0.1
    root_pos: float = 0.1
    root_vel: float = 0.1
    site_pos: float = 0.6
    site_ori: float = 0.01
    site_vel: float = 0.1


@dataclass
class RewardScales:
    """The `k` in exp(-k * error). The source gives no usable values (garbled), so these are
    chosen so that a typical early-training error gives a term of about exp(-1)."""

    qpos: float = 10.0  # mean squared joint angle error, rad^2
    qvel: float = 0.05  # mean squared joint velocity error, (rad/s)^2
    root_pos: float = 10.0  # squared root position error, m^2
    root_vel: float = 1.0  # squared root linear velocity error, (m/s)^2
    site_pos: float = 40.0  # mean squared site position error relative to the pelvis, m^2
    site_ori: float = 2.0  # mean squared site orientation error, rad^2
    site_vel: float = 1.0  # mean squared site velocity error relative to the pelvis, (m/s)^2


@dataclass
class ImitationConfig:
    RECIPES: ClassVar[tuple[str, ...]] = ("tracking",)

    recipe: str = "tracking"
    """The task's term lists (`tasks/recipes/`): 'tracking' (MuscleMimic motion tracking); the
    gait study's 'gait-tracking' and 'thesis' take a `GaitConfig`."""
    body: str = "legs22"
    """Registered body name (see `biomimic bodies`)."""
    motion: str = "walk"
    """A .npz Motion, 'walk' for the body's bundled level walk, or a motion library folder
    (written by `biomimic retarget`) to train on many clips."""
    split: str = "train"
    """Which split list of a motion library to use ('train', 'test' or 'all')."""
    sampling: str = "adaptive"
    """How episodes pick a library clip: 'adaptive' (by recent failure rate) or 'uniform'."""
    start_segments: int = 1
    """Equal parts each clip's start frames are cut into, each with its own failure rate for
    adaptive sampling: with more than one, the starts a policy fails from (a phase of a walk)
    come up more often, not only the clips."""
    terrain: str = "level"
    """'level' ground, or 'rough': a seeded height field (flat for the first metres)."""
    terrain_height: float = 0.06
    """Rough terrain: largest height offset (m)."""
    terrain_seed: int = 0
    terrain_slope: float = 0.0
    """Rough terrain: optional incline after the flat start (rise per metre)."""
    ground_variants: int = 1
    """Grounds an episode draws from (domain randomization): variant k is rough ground with
    terrain seed terrain_seed + k and, with friction_range, its own friction; a full reset puts
    environment i on variant i % ground_variants, later episodes draw one at random. 1: one
    ground for all."""
    friction_range: tuple[float, ...] = ()
    """(low, high): each ground variant's sliding friction of ground and feet, drawn uniformly
    from this range; empty: the scene's 1.0."""
    follow_radius: float = 0.0
    """When > 0, the reference's horizontal position is pulled along with the body whenever its
    pelvis is further than this (m) from the reference's: the task then tracks the motion, not its
    place on the floor, so a body that walks a little slower than the reference is not pushed off
    the states it trained on over a long walk. 0: the reference stays where it is."""
    num_envs: int = 128
    backend: Backend = "mujoco_cpu"
    """Simulator backend (`sim/factory.py`)."""
    device: str = "cpu"
    """Torch device of the simulator's state and the task's tensors."""
    solver: SolverConfig = field(default_factory=SolverConfig)
    """The simulated model's constraint-solver settings (`--task.solver.solver cg`, ...)."""
    nthread: int = 0
    """MuJoCo threads (0: all cores)."""
    future_steps: tuple[int, ...] = (1, 4, 10)
    """Reference frames ahead (in control steps) given to the policy."""
    max_episode_steps: int = 1000
    action_mode: str = "absolute"
    """How actions become controls (`tasks/actions.py`): 'absolute' (excitations, or PD targets
    across each joint's range) or 'reference' (PD bodies: the reference's joint angles plus a
    correction of up to `action_scale` of each joint's half range)."""
    action_scale: float = 0.5
    site_deviation_threshold: float = 0.3
    """Terminate when the mean site deviation relative to the pelvis exceeds this (m). The public
    full-body config uses 1.0 for training; leg-only bodies span less, so the default is tighter."""
    root_deviation_threshold: float = 0.4
    """Terminate when the root is further than this from the reference root (m)."""
    start_noise: float = 0.0
    """Std of a random offset (rad) on every independent hinge at an episode's start: in training,
    starts off the reference state (the humanoid prior trains with 0.02); in evaluation, episodes
    of a deterministic policy from one start that differ (playback uses 0 unless told)."""
    weights: RewardWeights = field(default_factory=RewardWeights)
    scales: RewardScales = field(default_factory=RewardScales)
    seed: int = 0

    @classmethod
    def config_class(cls, data: dict) -> type[ImitationConfig]:
        """The config class whose recipe `data` (a config.json table) names: this one or a
        subclass that lists it. Tables written before recipes were named carry the gait study's
        `gait.recipe` instead ('none', 'tracking', 'thesis'); they are renamed in place."""
        legacy = data.get("gait") if isinstance(data.get("gait"), dict) else None
        if "recipe" not in data and legacy is not None and "recipe" in legacy:
            data["recipe"] = LEGACY_RECIPES.get(legacy.pop("recipe"), "?")
            if data["recipe"] == "tracking":
                data.pop("gait")
        recipe = data.get("recipe", "tracking")
        for sub in _subclasses(cls):
            if recipe in sub.RECIPES:
                return sub
        known = sorted({r for sub in _subclasses(cls) for r in sub.RECIPES})
        raise ConfigError(f"unknown task recipe {recipe!r}; recipes: {', '.join(known)}")


# What the gait study's `gait.recipe` was called before recipes had names of their own.
LEGACY_RECIPES = {"none": "tracking", "tracking": "gait-tracking", "thesis": "thesis"}


def _subclasses(cls: type) -> list[type]:
    return [cls] + [s for sub in cls.__subclasses__() for s in _subclasses(sub)]


def terrain_floor(terrain: str, height: float, seed: int, slope: float = 0.0) -> Floor | None:
    if terrain == "level":
        return None
    if terrain == "rough":
        return RoughTerrain(max_height=height, seed=seed, slope=slope)
    raise ConfigError(f"terrain must be 'level' or 'rough', got {terrain!r}")


def check_imitation_config(cfg: ImitationConfig) -> None:
    """Settings with no meaning, named before a scene is compiled."""
    if cfg.num_envs < 1:
        raise ConfigError(f"num_envs must be at least 1, got {cfg.num_envs}")
    check_device(cfg.device)
    mu = cfg.friction_range
    if mu and not (len(mu) == 2 and 0 < mu[0] <= mu[1]):
        raise ConfigError(f"friction_range must be (low, high) with 0 < low <= high, got {cfg.friction_range}")
    if cfg.follow_radius < 0:
        raise ConfigError(f"follow_radius must be >= 0 (0: off), got {cfg.follow_radius}")
    if cfg.ground_variants < 1:
        raise ConfigError(f"ground_variants must be at least 1, got {cfg.ground_variants}")
    if cfg.start_segments < 1:
        raise ConfigError(f"start_segments must be at least 1, got {cfg.start_segments}")
    terrain_floor(cfg.terrain, cfg.terrain_height, cfg.terrain_seed, cfg.terrain_slope)
    check_action_mode(cfg.action_mode, cfg.action_scale)
    if cfg.start_noise < 0:
        raise ConfigError(f"start_noise must be >= 0 (0: off), got {cfg.start_noise}")
