"""The seat a motion sits on, as data beside the motion (its metadata's `seat`), so a clip that
starts seated (a get-up, the help-up pair's recipient) is simulated on something to sit on: without
it, tracking the seated frames means falling through the air.

A seat is a world-aligned box from the floor up to its top, optionally with a back. Generated
pairs know theirs; for motion capture (CMU's "get up from chair") `infer_seat` centres a footprint
under the pelvis over the seated frames, draws its sides in where a hand, wrist or elbow reaches
below the top beside the thighs, puts the top as high as no seated frame's pelvis or thighs go into
it, and, given the body's heading, stands a back where the trunk is furthest back.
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
SEAT_CLEARANCE = 0.01  # m left between a drawn-in side and the limb that drew it in
MIN_SEAT_SIZE = 0.25  # m: a narrower seat than this leaves no room for pelvis and thighs
TRUNK_BODIES = ("pelvis", "spine1", "spine2", "spine3", "l_collar", "r_collar")  # what leans on a chair back
HEAD_BODIES = ("neck", "head")  # lean on a high back too, where they reach below its top (a reclined sitter)
BACKREST_HEIGHT = 0.6  # m above the seat top: a high back, to the shoulders of a seated adult
BACKREST_THICKNESS = 0.05  # m


@dataclass(frozen=True)
class Seat:
    """A box on the floor (world frame): its top's height, its x extent, its width about `y`;
    optionally a backrest, a world-aligned box given by its (min, max) corners."""

    height: float
    x_min: float
    x_max: float
    width: float = 0.5
    y: float = 0.0
    back: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    def as_metadata(self) -> dict:
        meta = {"type": "box", "height": self.height, "x": [self.x_min, self.x_max], "width": self.width, "y": self.y}
        return meta if self.back is None else meta | {"back": [list(self.back[0]), list(self.back[1])]}

    def box(self, shift: tuple[float, float] = (0.0, 0.0)) -> Box:
        """The seat as a scene box (`bodies.scene.build_scene(..., boxes={"seat": ...})`), moved
        horizontally by `shift`."""
        center = (0.5 * (self.x_min + self.x_max) + shift[0], self.y + shift[1], 0.5 * self.height)
        return Box(center, (0.5 * (self.x_max - self.x_min), 0.5 * self.width, 0.5 * self.height))

    def boxes(self, name: str, shift: tuple[float, float] = (0.0, 0.0)) -> list[tuple[str, Box]]:
        """The seat as scene boxes: `name`, and `name_back` for its backrest if it has one."""
        out = [(name, self.box(shift))]
        if self.back is not None:
            lo, hi = np.asarray(self.back[0]), np.asarray(self.back[1])
            center = 0.5 * (lo + hi) + np.array([shift[0], shift[1], 0.0])
            out.append((f"{name}_back", Box(tuple(center), tuple(0.5 * (hi - lo)))))
        return out

    @staticmethod
    def from_metadata(meta: dict, where: str = "motion") -> Seat:
        try:
            x_min, x_max = (float(v) for v in meta["x"])
            back = None
            if "back" in meta:
                lo, hi = (tuple(float(v) for v in corner) for corner in meta["back"])
                if len(lo) != 3 or len(hi) != 3:
                    raise ValueError("back: two corners of 3 numbers")
                back = (lo, hi)
            seat = Seat(float(meta["height"]), x_min, x_max, float(meta["width"]), float(meta.get("y", 0.0)), back)
        except (KeyError, TypeError, ValueError) as exc:
            raise MotionFormatError(
                f"{where}: metadata 'seat' must hold height, x [min, max], width (back: [[min], [max]]) ({exc})"
            ) from None
        volume = seat.back is None or all(a < b for a, b in zip(*seat.back, strict=True))
        if not (seat.height > 0 and seat.x_max > seat.x_min and seat.width > 0 and volume):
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


def infer_seat(
    motion,
    model: mujoco.MjModel,
    sitting_bodies: tuple[str, ...] = SITTING_BODIES,
    forward_axis: tuple[float, float, float] | None = None,
) -> Seat:
    """The seat under the motion's seated frames: those from the start while the pelvis (the free
    root) is below `SEATED_FRACTION` of its highest. `model`: the motion's body. With
    `forward_axis` (the body's, at its standing pose) the seat gets a backrest: a chair's."""
    height = motion.qpos[:, 2]
    standing = height >= SEATED_FRACTION * height.max()
    seated = int(np.argmax(standing)) if standing.any() else motion.num_frames
    name = motion.metadata.get("name", "motion")
    if seated < 2:
        raise MotionFormatError(f"{name}: does not start seated (pelvis above {SEATED_FRACTION:.0%} of its highest)")
    bodies = [model.body(b).id for b in sitting_bodies]
    sitting = np.flatnonzero(np.isin(model.geom_bodyid, bodies))
    others = np.flatnonzero((model.geom_bodyid != 0) & ~np.isin(model.geom_bodyid, bodies))
    data = mujoco.MjData(model)
    poses = motion.qpos[:seated]
    center = (float(poses[:, 0].mean()), float(poses[:, 1].mean()))
    sides = np.array([center[0] - SEAT_DEPTH / 2, center[0] + SEAT_DEPTH / 2, center[1] - SEAT_WIDTH / 2,
                      center[1] + SEAT_WIDTH / 2])  # fmt: skip
    back = None if forward_axis is None else _back_face(model, data, poses, forward_axis)
    if back is not None:  # the seat reaches back to its backrest
        axis, sign, face = back
        sides[2 * axis + (sign > 0)] = face
    top = min(float(lowest_points(model, data, sitting).min()) for _ in _posed(model, data, poses))
    for _ in range(3):  # sides drawn in, then the top under what still sits over them: settles in one or two
        for _ in _posed(model, data, poses):
            below = others[lowest_points(model, data, others) < top]
            for g, half in zip(below, horizontal_half_extents(model, data, below), strict=True):
                _clear(sides, data.geom_xpos[g, :2], half, center)
        raised = _seat_top(model, data, poses, sitting, sides, top, name)
        if raised == top:
            break
        top = raised
    for axis_name, (lo, hi) in (("x", sides[:2]), ("y", sides[2:])):
        if hi - lo < MIN_SEAT_SIZE:
            raise MotionFormatError(
                f"{name}: arms or legs reach under the seat top ({top:.3f} m) beside the pelvis, leaving "
                f"{hi - lo:.2f} m of seat along {axis_name} (under {MIN_SEAT_SIZE} m): give the seat by hand"
            )
    seat = Seat(top, float(sides[0]), float(sides[1]), float(sides[3] - sides[2]), float(0.5 * (sides[2] + sides[3])))
    if back is None:
        return seat
    axis, sign, face = back
    face = _behind_head(model, data, poses, axis, sign, face, top + BACKREST_HEIGHT)
    lo, hi = np.array([sides[0], sides[2], top]), np.array([sides[1], sides[3], top + BACKREST_HEIGHT])
    lo[axis], hi[axis] = sorted((face, face + sign * BACKREST_THICKNESS))
    return dataclasses.replace(seat, back=(tuple(map(float, lo)), tuple(map(float, hi))))


def _posed(model: mujoco.MjModel, data: mujoco.MjData, poses: np.ndarray):
    """Put `data` in each of `poses` in turn (positions only), yielding the frame index."""
    for k, q in enumerate(poses):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        yield k


def _back_face(model, data, poses: np.ndarray, forward_axis) -> tuple[int, float, float]:
    """Where a chair's back stands: the world axis (0: x, 1: y) nearest the subject's mean
    heading over `poses`, the side the back is on (+1: towards +axis) and its front face's
    coordinate, where the trunk is furthest back, so the trunk leans on it there (a subject
    reclined on a chair's back, as CMU's seated get-ups start, falls over backwards on a stool)."""
    trunk = [model.body(b).id for b in TRUNK_BODIES]
    geoms = np.flatnonzero(np.isin(model.geom_bodyid, trunk))
    root = int(model.jnt_bodyid[0])
    inverse0 = np.empty(4)
    mujoco.mju_negQuat(inverse0, model.qpos0[3:7])
    heading, rear = np.zeros(3), []
    for _ in _posed(model, data, poses):
        turn, ahead = np.empty(4), np.empty(3)
        mujoco.mju_mulQuat(turn, data.xquat[root], inverse0)
        mujoco.mju_rotVecQuat(ahead, np.asarray(forward_axis, dtype=float), turn)
        heading += ahead
        rear.append((data.geom_xpos[geoms, :2].copy(), horizontal_half_extents(model, data, geoms)))
    axis = int(np.argmax(np.abs(heading[:2])))
    sign = -float(np.sign(heading[axis]))
    face = max(float((sign * pos[:, axis] + half[:, axis]).max()) for pos, half in rear) * sign
    return axis, sign, face


def _behind_head(model, data, poses: np.ndarray, axis: int, sign: float, face: float, top: float) -> float:
    """`face` moved back past the neck and head where, in any of `poses`, they reach below `top`
    (the backrest's) behind it: a backrest placed by the trunk alone goes into the head of a
    sitter reclined further than it sits upright."""
    geoms = np.flatnonzero(np.isin(model.geom_bodyid, [model.body(b).id for b in HEAD_BODIES]))
    for _ in _posed(model, data, poses):
        low = geoms[lowest_points(model, data, geoms) < top]
        if len(low):
            rear = sign * data.geom_xpos[low, axis] + horizontal_half_extents(model, data, low)[:, axis]
            face = sign * max(sign * face, float(rear.max()))
    return face


def _seat_top(model, data, poses: np.ndarray, geoms: np.ndarray, sides: np.ndarray, low: float, name: str) -> float:
    """The highest top a box on the footprint `sides` (x min, x max, y min, y max) can have
    without `geoms` going into it in any of `poses`: at least `low`, their lowest point anywhere
    (a thigh's lowest point is often at the knee, in front of the seat). Bisected on MuJoCo's own
    geom distance, in a world of copies of the geoms and the box placed by hand."""
    spec = mujoco.MjSpec()
    for g in geoms:
        spec.worldbody.add_geom(type=mujoco.mjtGeom(int(model.geom_type[g])), size=model.geom_size[g].copy())
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.1])
    probe, box = spec.compile(), len(geoms)
    pd = mujoco.MjData(probe)
    frames = [(data.geom_xpos[geoms].copy(), data.geom_xmat[geoms].copy()) for _ in _posed(model, data, poses)]
    center, half = 0.5 * (sides[0::2] + sides[1::2]), 0.5 * (sides[1::2] - sides[0::2])
    pd.geom_xmat[box] = np.eye(3).ravel()

    def clearance(top: float) -> float:
        pd.geom_xpos[box], probe.geom_size[box] = (*center, 0.5 * top), (*half, 0.5 * top)
        worst = np.inf
        for pos, mat in frames:  # the distance reads the poses in the data: no kinematics
            pd.geom_xpos[:box], pd.geom_xmat[:box] = pos, mat
            worst = min(worst, min(mujoco.mj_geomDistance(probe, pd, k, box, 1.0, None) for k in range(box)))
        return worst

    lo, hi = low - 1e-3, float(poses[:, 2].max())
    if clearance(hi) > 0:
        raise MotionFormatError(f"{name}: no part of the pelvis or thighs is over the seat in any seated frame")
    for _ in range(30):  # to well under a micrometre
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if clearance(mid) > 0 else (lo, mid)
    return lo


def horizontal_half_extents(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> np.ndarray:
    """(G, 2) each geom's half extent along world x and y now: exact for spheres, capsules and
    boxes, the bounding sphere otherwise."""
    out = np.empty((len(geoms), 2))
    for k, g in enumerate(geoms):
        size, rot, kind = model.geom_size[g], data.geom_xmat[g].reshape(3, 3), model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            out[k] = size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            out[k] = size[1] * np.abs(rot[:2, 2]) + size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            out[k] = np.abs(rot[:2, :]) @ size
        else:
            out[k] = model.geom_rbound[g]
    return out


def _clear(sides: np.ndarray, center: np.ndarray, half: np.ndarray, seated_at: tuple[float, float]) -> None:
    """Move one side of the seat (`sides`: x min, x max, y min, y max, in place) in just far
    enough that a geom reaching below its top (a hand beside the thigh) no longer overlaps it:
    the side that gives up least, never past where the pelvis sat."""
    lo, hi = center - half, center + half
    if not (lo[0] < sides[1] and hi[0] > sides[0] and lo[1] < sides[3] and hi[1] > sides[2]):
        return
    options = []  # (how far the side moves, which side, where to)
    for axis in (0, 1):
        low_side, high_side = 2 * axis, 2 * axis + 1
        if hi[axis] <= seated_at[axis] or lo[axis] > seated_at[axis]:  # the geom lies to one side of the pelvis
            if lo[axis] > seated_at[axis]:
                options.append((sides[high_side] - lo[axis], high_side, lo[axis] - SEAT_CLEARANCE))
            else:
                options.append((hi[axis] - sides[low_side], low_side, hi[axis] + SEAT_CLEARANCE))
    if options:
        _, side, to = min(options)
        sides[side] = to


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
        boxes.extend(seat.boxes(f"seat{k}", (dx, 0.0)))
    return placed, tuple(boxes)
