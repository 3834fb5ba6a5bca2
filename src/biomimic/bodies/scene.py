"""Scene building: a registered body placed in a world with a floor, light and camera, via MjSpec."""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import mujoco
import numpy as np

from biomimic.bodies.entity import EntityIndex
from biomimic.bodies.registry import (
    BodyInfo,
    add_mimic_sites,
    body_info,
    degrees_of_freedom,
    has_free_root,
    independent_joints,
    muscle_ids,
)
from biomimic.errors import ConfigError


@dataclass(frozen=True)
class Floor:
    """Level ground. Friction is MuJoCo's (sliding, torsional, rolling)."""

    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    size: float = 50.0


@dataclass(frozen=True)
class RoughTerrain(Floor):
    """Level ground with a seeded height field along the walking direction (+x).

    Heights are smooth random bumps between 0 and `max_height`, zero over the first `flat_start`
    metres so that episodes start on level ground. The height field uses the same friction and
    contact settings as the floor, so feet meet both alike.
    """

    max_height: float = 0.06
    length: float = 40.0
    width: float = 4.0
    resolution: float = 0.05  # metres per height sample
    bump_size: float = 0.4  # metres between random control points
    flat_start: float = 2.0
    seed: int = 0
    slope: float = 0.0
    """Optional incline after the flat start (rise per metre along +x; negative: downhill is not
    supported, the ground cannot go below the floor)."""

    @property
    def top(self) -> float:
        """Highest point of the terrain (m): the height field's elevation scale."""
        return self.max_height + max(0.0, self.slope) * max(0.0, self.length - self.flat_start)

    def heights(self) -> np.ndarray:
        """(nrow along y, ncol along x) heights in [0, 1], to be scaled by `top`."""
        bumps = self._bumps()
        x = np.linspace(0.0, self.length, bumps.shape[1])
        incline = max(0.0, self.slope) * np.clip(x - self.flat_start, 0.0, None)
        return (self.max_height * bumps + incline[None, :]) / max(self.top, 1e-9)

    def _bumps(self) -> np.ndarray:
        """Smooth random bumps in [0, 1], zero over the flat start."""
        rng = np.random.default_rng(self.seed)
        ncol, nrow = int(self.length / self.resolution) + 1, int(self.width / self.resolution) + 1
        coarse = rng.random((int(self.width / self.bump_size) + 2, int(self.length / self.bump_size) + 2))
        # Bilinear upsampling of the control points gives bumps without steps.
        ys = np.linspace(0, coarse.shape[0] - 1, nrow)
        xs = np.linspace(0, coarse.shape[1] - 1, ncol)
        y0, x0 = np.minimum(ys.astype(int), coarse.shape[0] - 2), np.minimum(xs.astype(int), coarse.shape[1] - 2)
        wy, wx = (ys - y0)[:, None], (xs - x0)[None, :]
        grid = (
            (1 - wy) * (1 - wx) * coarse[y0][:, x0]
            + (1 - wy) * wx * coarse[y0][:, x0 + 1]
            + wy * (1 - wx) * coarse[y0 + 1][:, x0]
            + wy * wx * coarse[y0 + 1][:, x0 + 1]
        )
        x = np.linspace(0.0, self.length, ncol)
        ramp = np.clip((x - self.flat_start) / 0.5, 0.0, 1.0)  # rise over half a metre after the flat start
        grid = (grid - grid.min()) * ramp[None, :]
        return grid / max(grid.max(), 1e-9)


def _add_terrain(spec: mujoco.MjSpec, terrain: RoughTerrain) -> None:
    heights = terrain.heights()
    spec.add_hfield(
        name="terrain",
        size=[terrain.length / 2, terrain.width / 2, terrain.top, 0.05],
        nrow=heights.shape[0],
        ncol=heights.shape[1],
        userdata=heights.ravel().tolist(),
    )
    spec.worldbody.add_geom(
        name="terrain",
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname="terrain",
        pos=[terrain.length / 2, 0.0, 0.0],
        material="grid",
        friction=list(terrain.friction),
        contype=1,
        conaffinity=1,
        condim=3,
    )


def _add_environment(spec: mujoco.MjSpec, floor: Floor) -> None:
    spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        width=512,
        height=512,
        rgb1=[0.32, 0.36, 0.40],
        rgb2=[0.24, 0.27, 0.30],
    )
    spec.add_material(name="grid", textures=["", "grid"], texrepeat=[1, 1], texuniform=True, reflectance=0.05)
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[floor.size, floor.size, 0.05],
        material="grid",
        friction=list(floor.friction),
        contype=1,
        conaffinity=1,
        condim=3,
    )
    if isinstance(floor, RoughTerrain):
        _add_terrain(spec, floor)
    spec.worldbody.add_light(
        name="sun",
        pos=[0, 0, 4],
        dir=[0, 0.2, -1],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.7, 0.7, 0.7],
        castshadow=False,
    )
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720


@dataclass
class Body:
    """A compiled body in its scene, with the indices tasks and simulators use."""

    info: BodyInfo
    model: mujoco.MjModel

    def __post_init__(self) -> None:
        m = self.model
        self.name = self.info.name
        self.muscles = muscle_ids(m)
        self.mimic_site_ids = np.array([m.site(n).id for n, _ in self.info.mimic_sites], dtype=np.int64)
        self.free_root = has_free_root(m)
        self.foot_sensor_adr = np.array([m.sensor_adr[m.sensor(n).id] for n in self.info.foot_sensors], dtype=np.int64)
        self.joints = independent_joints(m)
        self.dof = degrees_of_freedom(m)
        self.mass = float(m.body_subtreemass[0])
        self.control_substeps = self.info.control_substeps(m.opt.timestep)
        self.entity = EntityIndex.of(m, self.name, "", self.info).in_simulator(0, 0)  # the scene's one entity

    @property
    def control_hz(self) -> float:
        """Control steps per second (100 for the muscle bodies, 30 for the PD humanoid)."""
        return 1.0 / (self.control_substeps * self.model.opt.timestep)

    @property
    def joint_names(self) -> list[str]:
        return [self.model.joint(j).name for j in range(self.model.njnt)]

    @property
    def muscle_names(self) -> list[str]:
        return [self.model.actuator(i).name for i in self.muscles]

    def summary(self) -> dict:
        m = self.model
        return {
            "name": self.name,
            "dof": self.dof,
            "nq": m.nq,
            "nv": m.nv,
            "joints": len(self.joints),
            "muscles": len(self.muscles),
            "actuators": m.nu,
            "mass_kg": round(self.mass, 1),
            "mimic_sites": [n for n, _ in self.info.mimic_sites],
            "description": self.info.description,
        }


def build_spec(name: str, floor: Floor | None = None, boxes: tuple[tuple[str, Box], ...] = ()) -> mujoco.MjSpec:
    info = body_info(name)
    spec = info.build()
    add_mimic_sites(spec, info)
    _add_environment(spec, floor or Floor())
    _add_boxes(spec, dict(boxes))
    return spec


@functools.lru_cache(maxsize=8)
def load_body(name: str, floor: Floor | None = None, boxes: tuple[tuple[str, Box], ...] = ()) -> Body:
    """Build and compile a body in its scene (cached: compiling the full body takes a second),
    with static `boxes` (name, box) such as the seat a clip sits on."""
    return Body(info=body_info(name), model=compile_spec(build_spec(name, floor, boxes)))


@dataclass
class Scene:
    """A compiled world of named entities (e.g. a supporter and a recipient), each with its
    index; the simulator tracks every entity's mimic sites and foot sensors, entity by entity."""

    model: mujoco.MjModel
    entities: dict[str, EntityIndex]
    control_hz: float = 100.0

    @property
    def site_ids(self) -> np.ndarray:
        return np.concatenate([e.site_ids for e in self.entities.values()])

    @property
    def foot_sensor_adr(self) -> np.ndarray:
        return np.concatenate([e.foot_sensor_adr for e in self.entities.values()])

    @property
    def control_substeps(self) -> int:
        return max(1, round(1.0 / (self.control_hz * self.model.opt.timestep)))


_OPTIONS = ("timestep", "integrator", "iterations", "ls_iterations", "solver", "cone", "jacobian", "tolerance")


@dataclass(frozen=True)
class Box:
    """A static box in the world (a seat, a bed): centre and half sizes (m)."""

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]


def build_scene(
    entities: dict[str, str],
    floor: Floor | None = None,
    positions: dict[str, tuple[float, float, float]] | None = None,
    boxes: dict[str, Box] | None = None,
) -> Scene:
    """Registered bodies attached under `<name>/` prefixes (placed at `positions`, default the
    origin) in one world with a floor and static `boxes` (geoms named by their keys). The
    physics options are the first body's; bodies with another time step cannot share a world."""
    if not entities:
        raise ConfigError("a scene needs at least one entity")
    spec = mujoco.MjSpec()
    infos = {name: body_info(body) for name, body in entities.items()}
    first = next(iter(infos.values()))
    for k, (name, info) in enumerate(infos.items()):
        if "/" in name or not name:
            raise ConfigError(f"entity names are plain words (they become the prefix '<name>/'), got {name!r}")
        child = info.build()
        add_mimic_sites(child, info)
        if k == 0:
            for option in _OPTIONS:
                setattr(spec.option, option, getattr(child.option, option))
        elif child.option.timestep != spec.option.timestep or info.control_hz != first.control_hz:
            step, scene_step = child.option.timestep, spec.option.timestep
            raise ConfigError(
                f"entity {name!r} steps at {step} s and {info.control_hz:g} Hz, the scene at {scene_step} s and "
                f"{first.control_hz:g} Hz"
            )
        frame = spec.worldbody.add_frame(pos=list((positions or {}).get(name, (0.0, 0.0, 0.0))))
        spec.attach(child, prefix=f"{name}/", frame=frame)
    _add_environment(spec, floor or Floor())
    _add_boxes(spec, boxes or {})
    model = compile_spec(spec)
    indices, site, foot = {}, 0, 0
    for name, info in infos.items():
        index = EntityIndex.of(model, name, f"{name}/", info).in_simulator(site, foot)
        site, foot = site + len(index.site_ids), foot + len(index.foot_sensor_adr)
        indices[name] = index
    return Scene(model, indices, first.control_hz)


def _add_boxes(spec: mujoco.MjSpec, boxes: dict[str, Box]) -> None:
    for name, box in boxes.items():
        spec.worldbody.add_geom(
            name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(box.center), size=list(box.half_size),
            rgba=[0.55, 0.45, 0.35, 1.0], friction=[1.0, 0.005, 0.0001],
        )  # fmt: skip


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the packaged models' empty attach prefixes, see biomimic.logs
        return spec.compile()


def terrain_heights(model: mujoco.MjModel, floor: RoughTerrain) -> np.ndarray:
    """`floor`'s heights for the model's height field (normalized to its elevation scale), for
    a ground variant (`sim.base.GroundVariants`): the model must have been compiled with a
    terrain of the same size and top, so that only the heights differ."""
    hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "terrain")
    heights = floor.heights()
    if hid < 0 or heights.shape != (model.hfield_nrow[hid], model.hfield_ncol[hid]):
        raise ValueError(f"the model has no height field of this terrain's size {heights.shape}")
    if not np.isclose(model.hfield_size[hid, 2], floor.top):
        raise ValueError(f"the model's terrain is {model.hfield_size[hid, 2]:.3f} m high, this one {floor.top:.3f} m")
    return heights
