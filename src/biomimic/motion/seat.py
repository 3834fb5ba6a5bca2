"""The seat a motion sits on, as data beside the motion (its metadata's `seat`), so a clip that
starts seated (a get-up, the help-up pair's recipient) is simulated on something to sit on: without
it, tracking the seated frames means falling through the air.

A seat is a world-aligned box from the floor up to its top. Generated pairs know theirs; for
motion capture (CMU's "get up from chair") `infer_seat` puts the top just under the lowest point of
the pelvis and thighs over the seated frames, centred under the pelvis.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

from biomimic.bodies.scene import Box
from biomimic.errors import MotionFormatError

SITTING_BODIES = ("pelvis", "l_hip", "r_hip")  # the humanoid's pelvis and thighs
SEAT_DEPTH = 0.4  # m, front to back, centred under the pelvis (a chair's seat is 0.40-0.45)
SEAT_WIDTH = 0.45  # m
SEATED_FRACTION = 0.7  # a frame is seated while the pelvis is below this share of its highest


@dataclass(frozen=True)
class Seat:
    """A box on the floor (world frame): its top's height, its x extent, its width about `y`."""

    height: float
    x_min: float
    x_max: float
    width: float = 0.5
    y: float = 0.0

    def as_metadata(self) -> dict:
        return {"type": "box", "height": self.height, "x": [self.x_min, self.x_max], "width": self.width, "y": self.y}

    def box(self, shift: tuple[float, float] = (0.0, 0.0)) -> Box:
        """The seat as a scene box (`bodies.scene.build_scene(..., boxes={"seat": ...})`), moved
        horizontally by `shift`."""
        center = (0.5 * (self.x_min + self.x_max) + shift[0], self.y + shift[1], 0.5 * self.height)
        return Box(center, (0.5 * (self.x_max - self.x_min), 0.5 * self.width, 0.5 * self.height))

    @staticmethod
    def from_metadata(meta: dict, where: str = "motion") -> Seat:
        try:
            x_min, x_max = (float(v) for v in meta["x"])
            seat = Seat(float(meta["height"]), x_min, x_max, float(meta["width"]), float(meta.get("y", 0.0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise MotionFormatError(f"{where}: metadata 'seat' must hold height, x [min, max], width ({exc})") from None
        if not (seat.height > 0 and seat.x_max > seat.x_min and seat.width > 0):
            raise MotionFormatError(f"{where}: metadata 'seat' has no volume: {meta}")
        return seat

    @staticmethod
    def of(motion) -> Seat | None:
        """The seat of a `Motion` or `PairMotion`, None where it has none."""
        meta = motion.metadata.get("seat")
        return None if meta is None else Seat.from_metadata(meta, motion.metadata.get("name", "motion"))


def lowest_points(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> np.ndarray:
    """Each geom's lowest world height now: exact for spheres, capsules and boxes, the bounding
    sphere otherwise."""
    out = np.empty(len(geoms))
    for k, g in enumerate(geoms):
        z, size, rot = data.geom_xpos[g, 2], model.geom_size[g], data.geom_xmat[g].reshape(3, 3)
        kind = model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            out[k] = z - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            out[k] = z - size[1] * abs(rot[2, 2]) - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            out[k] = z - np.abs(rot[2, :]) @ size
        else:
            out[k] = z - model.geom_rbound[g]
    return out


def infer_seat(motion, model: mujoco.MjModel, sitting_bodies: tuple[str, ...] = SITTING_BODIES) -> Seat:
    """The seat under the motion's seated frames: those from the start while the pelvis (the free
    root) is below `SEATED_FRACTION` of its highest. `model`: the motion's body."""
    height = motion.qpos[:, 2]
    standing = height >= SEATED_FRACTION * height.max()
    seated = int(np.argmax(standing)) if standing.any() else motion.num_frames
    name = motion.metadata.get("name", "motion")
    if seated < 2:
        raise MotionFormatError(f"{name}: does not start seated (pelvis above {SEATED_FRACTION:.0%} of its highest)")
    bodies = [model.body(b).id for b in sitting_bodies]
    geoms = np.flatnonzero(np.isin(model.geom_bodyid, bodies))
    data = mujoco.MjData(model)
    low = np.inf
    for frame in range(seated):
        data.qpos[:] = motion.qpos[frame]
        mujoco.mj_kinematics(model, data)
        low = min(low, float(lowest_points(model, data, geoms).min()))
    x, y = float(motion.qpos[:seated, 0].mean()), float(motion.qpos[:seated, 1].mean())
    return Seat(height=low, x_min=x - SEAT_DEPTH / 2, x_max=x + SEAT_DEPTH / 2, width=SEAT_WIDTH, y=y)


PATCH_SPACING = 100.0  # m between clip patches along x: more than an episode walks


def lay_out(motions: list) -> tuple[list, tuple[tuple[str, Box], ...]]:
    """One world for a library of clips where some sit: each seated clip is moved to its own
    patch of floor (`PATCH_SPACING` along x, with its seat), since every environment shares one
    model and a chair in the middle of a walk would be in the walker's way. Clips without seats
    stay where they are; with no seat at all nothing changes. Returns the clips and the boxes
    (`bodies.scene.load_body(..., boxes=...)`)."""
    seats = [Seat.of(m) for m in motions]
    if not any(seats):
        return list(motions), ()
    placed, boxes, patch = [], [], 0
    for k, (m, seat) in enumerate(zip(motions, seats, strict=True)):
        if seat is None:
            placed.append(m)
            continue
        patch += 1
        dx = patch * PATCH_SPACING
        qpos = m.qpos.copy()
        qpos[:, 0] += dx
        site_pos = None if m.site_pos is None else m.site_pos + np.array([dx, 0.0, 0.0])
        placed.append(dataclasses.replace(m, qpos=qpos, site_pos=site_pos))
        boxes.append((f"seat{k}", seat.box((dx, 0.0))))
    return placed, tuple(boxes)
