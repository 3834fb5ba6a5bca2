"""Seated starts a recorded get-up lacks, made from it: a scoot forward on the seat, a deeper recline.

People rising from a chair often first move the pelvis forward to the seat's front edge; CMU's
111_10 does, 11 cm in its first second, rocking from one buttock to the other (its hip line,
in the BVH, rolls from -13 to +22 degrees and back while its yaw stays within 10); a get-up
recorded without it teaches a tracking policy nothing of that skill. `seated_scoot` moves the
sitter back on the seat at the start and brings it forward to the recorded pose, the feet
planted: every site above the legs moves rigidly (a slide, and optionally a hip walk's turns
about the loaded hip, the other side lifted: mostly yaw, or mostly roll for a rock), each knee
is placed again by two-link inverse kinematics with the thigh and shank lengths of its frame
(the knee kept on the side it bent to) and the thigh and shank orientations turned with them.
`seated_recline` starts a get-up further reclined against the chair's back (111_10 starts with
its pelvis tilted 38 degrees back, CMU's other get-ups 15-24) and brings the trunk up to the
recorded pose. Both work on points named by a body's mimic sites, so every source format gets
them alike."""

from __future__ import annotations

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.markers import MarkerSet
from biomimic.motion.retarget import minimal_rotation

UP = np.array([0.0, 0.0, 1.0])
SIDES = ("l", "r")
PLANTED = ("ankle", "toe")  # the feet stay where they were recorded


def _name(markers: MarkerSet, joint: str, side: str) -> int:
    if f"mimic_{joint}_{side}" in markers.names:
        return markers.names.index(f"mimic_{joint}_{side}")
    raise MotionFormatError(
        f"{markers.source or 'markers'}: a seated scoot needs the {joint}_{side} site (hips, knees and ankles "
        f"move the legs); the points are {', '.join(markers.names[:12])}"
    )


def _frames_of(markers: MarkerSet, seconds: float, what: str) -> int:
    """The frames a change of the first `seconds` spans, which must leave the clip's end as recorded."""
    frames = int(round(seconds * markers.fps))
    if frames >= markers.num_frames:
        raise MotionFormatError(
            f"{markers.source or 'markers'}: a {seconds:g} s {what} is longer than the clip "
            f"({markers.num_frames / markers.fps:.2f} s)"
        )
    return frames


def forward_of(markers: MarkerSet) -> np.ndarray:
    """The subject's horizontal facing at the first frame, from its left-right hip line."""
    left, right = markers.positions[0, _name(markers, "hip", "l")], markers.positions[0, _name(markers, "hip", "r")]
    forward = np.cross(left - right, UP)
    forward[2] = 0.0
    return forward / np.linalg.norm(forward)


def smoothstep(s: np.ndarray) -> np.ndarray:
    """0 to 1 with zero slope at both ends, so the slide starts and stops without a jerk."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def axis_rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations by `angles` (T,) about the unit `axis` (Rodrigues' formula)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    sin, cos = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + sin * k + (1 - cos) * (k @ k)


def hip_walk(swing: np.ndarray, forward: np.ndarray, roll_per_yaw: float) -> np.ndarray:
    """(T, 3, 3) the pelvis turns of a hip walk: `swing` (T,) > 0 turns the body right about
    its right hip with the left side lifted (the left hip swung forward), < 0 the mirror."""
    return axis_rotations(forward, roll_per_yaw * swing) @ axis_rotations(UP, -swing)


def two_link_knee(hip: np.ndarray, ankle: np.ndarray, thigh: np.ndarray, shank: np.ndarray, bend: np.ndarray):
    """(T, 3) knees at `thigh` from the hips and `shank` from the ankles, in the plane of the leg
    and the unit `bend` direction (T, 3) they bent to."""
    leg = ankle - hip
    reach = np.linalg.norm(leg, axis=-1)
    if (reach >= thigh + shank).any():
        raise MotionFormatError("a seated scoot stretches a leg straight (a hip beyond thigh + shank from its ankle)")
    along = leg / reach[:, None]
    a = (thigh**2 - shank**2 + reach**2) / (2 * reach)
    h = np.sqrt(np.maximum(thigh**2 - a**2, 0.0))
    normal = bend - (bend * along).sum(-1, keepdims=True) * along
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return hip + a[:, None] * along + h[:, None] * normal


def seated_scoot(
    markers: MarkerSet,
    back: float,
    seconds: float,
    lift: float = 0.05,
    swing_deg: float = 0.0,
    swings: int = 1,
    roll_per_yaw: float = 0.6,
) -> MarkerSet:
    """`markers` (site-named, metres, z up) with the body above the legs `back` thigh lengths
    further back at the first frame, sliding forward to the recorded pose over the first
    `seconds`, `lift` thigh lengths up at the slide's middle (the pelvis unloaded from the seat);
    with `swing_deg`, a hip walk on the way: `swings` turns each way about the loaded hip, up to
    `swing_deg` of yaw and `roll_per_yaw` times as much roll, the left hip forward first (negative
    `swing_deg`: the right). The clip must be seated over those
    seconds; the rest of it is unchanged."""
    if back <= 0 or seconds <= 0 or lift < 0 or swings < 1:
        raise MotionFormatError(
            f"a seated scoot needs back > 0, seconds > 0, lift >= 0 and swings >= 1; "
            f"got {back}, {seconds}, {lift}, {swings}"
        )
    frames = _frames_of(markers, seconds, "scoot")
    hips = {s: _name(markers, "hip", s) for s in SIDES}
    knees = {s: _name(markers, "knee", s) for s in SIDES}
    ankles = {s: _name(markers, "ankle", s) for s in SIDES}
    pos = markers.positions.copy()
    rot = None if markers.rotations is None else markers.rotations.copy()
    thigh_length = float(np.mean([np.linalg.norm(pos[0, hips[s]] - pos[0, knees[s]]) for s in SIDES]))
    forward, phase = forward_of(markers), np.arange(frames) / frames
    offset = (
        -back * thigh_length * (1.0 - smoothstep(phase))[:, None] * forward
        + lift * thigh_length * np.sin(np.pi * phase)[:, None] * UP
    )
    planted = {f"mimic_{joint}_{side}" for joint in PLANTED for side in SIDES}
    legs = set(knees.values()) | {i for i, name in enumerate(markers.names) if name in planted}
    moved = [i for i in range(len(markers.names)) if i not in legs]
    old = pos[:frames].copy()
    pos[:frames, moved] += offset[:, None, :]
    if swing_deg:  # each turn about the hip that stays down; no turn where the pivot changes sides
        swing = np.radians(swing_deg) * np.sin(np.pi * phase) * np.sin(2 * np.pi * swings * phase)
        turn = hip_walk(swing, forward, roll_per_yaw)
        pivot = np.where((swing > 0)[:, None], pos[:frames, hips["r"]], pos[:frames, hips["l"]])
        pos[:frames, moved] = pivot[:, None] + np.einsum("tij,tmj->tmi", turn, pos[:frames, moved] - pivot[:, None])
        if rot is not None:
            rot[:frames, moved] = turn[:, None] @ rot[:frames, moved]
    for side in SIDES:
        h, k, a = hips[side], knees[side], ankles[side]
        thigh = np.linalg.norm(old[:, h] - old[:, k], axis=-1)
        shank = np.linalg.norm(old[:, k] - old[:, a], axis=-1)
        try:
            pos[:frames, k] = two_link_knee(pos[:frames, h], pos[:frames, a], thigh, shank, old[:, k] - old[:, h])
        except MotionFormatError as error:
            raise MotionFormatError(f"{markers.source or 'markers'}, {side} leg: {error}") from None
        if rot is not None:  # a hip site carries the thigh's orientation, a knee site the shank's
            for joint, child in ((h, k), (k, a)):
                for t in range(frames):  # per frame: a 3x3 each, no batched form of minimal_rotation
                    was = old[t, child] - old[t, joint]
                    turn = minimal_rotation(was / np.linalg.norm(was), pos[t, child] - pos[t, joint])
                    rot[t, joint] = turn @ rot[t, joint]
    scoot = {"back_thigh_lengths": back, "seconds": seconds, "lift_thigh_lengths": lift}
    if swing_deg:
        scoot |= {"swing_deg": swing_deg, "swings": swings, "roll_per_yaw": roll_per_yaw}
    meta = dict(markers.metadata, scoot=scoot)
    return MarkerSet(markers.fps, list(markers.names), pos, rot, markers.source, meta)


def seated_recline(markers: MarkerSet, degrees: float, seconds: float) -> MarkerSet:
    """`markers` with everything above the thighs turned `degrees` further back about the hip
    line at the first frame (the pelvis and trunk reclined against the chair's back, the arms
    and head with them), coming up to the recorded pose over the first `seconds`; the legs are
    unchanged (the hip sites lie on the turning axis). The clip must be seated that long."""
    if degrees <= 0 or degrees >= 60 or seconds <= 0:
        raise MotionFormatError(f"a seated recline needs 0 < degrees < 60 and seconds > 0; got {degrees}, {seconds}")
    frames = _frames_of(markers, seconds, "recline")
    hips = {s: _name(markers, "hip", s) for s in SIDES}
    legs = {_name(markers, joint, s) for joint in ("knee", "ankle") for s in SIDES}
    legs |= {i for i, name in enumerate(markers.names) if name in {f"mimic_toe_{s}" for s in SIDES}}
    moved = [i for i in range(len(markers.names)) if i not in legs and i not in hips.values()]
    pos = markers.positions.copy()
    rot = None if markers.rotations is None else markers.rotations.copy()
    left, right = pos[:frames, hips["l"]], pos[:frames, hips["r"]]
    pivot = 0.5 * (left + right)
    phase = np.arange(frames) / frames
    angles = -np.radians(degrees) * (1.0 - smoothstep(phase))  # about the hip line (to the left): back
    for t in range(frames):  # one axis per frame: the hip line turns with the sitter
        axis = (left[t] - right[t]) / np.linalg.norm(left[t] - right[t])
        turn = axis_rotations(axis, angles[t : t + 1])[0]
        pos[t, moved] = pivot[t] + (pos[t, moved] - pivot[t]) @ turn.T
        if rot is not None:
            rot[t, moved] = turn @ rot[t, moved]
    meta = dict(markers.metadata, recline={"degrees": degrees, "seconds": seconds})
    return MarkerSet(markers.fps, list(markers.names), pos, rot, markers.source, meta)
