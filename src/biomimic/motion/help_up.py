"""A help-up pair made by the code, so tests and the demo need no licensed data: a recipient
seated on a box rises to standing while a supporter standing in front holds both hands and
pulls, then lets go and steps back.

Kinematically consistent by construction: each leg is solved in closed form (a planar two-link
chain from the hip to a planted ankle, the foot kept flat), so planted feet do not slide; the
supporter's arms are solved by damped least squares onto the recipient's hands (its palms on
the recipient's, from above), so the hands stay together through the lift; the recipient's
thighs rest on the box top until lift-off. Phases (s): reach 1.0, lean 0.8, rise 1.6, stand
0.6, release 0.6 (the supporter stops pulling), step back 1.2 (letting go in its first half).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from biomimic.bodies import load_body
from biomimic.motion.kinematics import site_poses
from biomimic.motion.library import write_library
from biomimic.motion.motion import Motion
from biomimic.motion.pair import PairMotion
from biomimic.motion.seat import Seat

RECIPIENT = "humanoid:height=1.68,mass=62,sex=female"
SUPPORTER = "humanoid:height=1.78,mass=76,sex=male"
PHASES = {"reach": 1.0, "lean": 0.8, "rise": 1.6, "stand": 0.6, "release": 0.6, "step": 1.2}
ARM_JOINTS = ("shoulder_x", "shoulder_y", "shoulder_z", "elbow_z")
HAND_GAP = 0.085  # m between the two hands' knuckle sites where they hold (palm on palm)


def _arms(forward: bool) -> dict[str, float]:
    """Arms forward and a little bent (where the first reach starts from), or down at the sides
    (before the reach and after the release)."""
    out = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        if forward:
            out[f"{side}_shoulder_z"] = -sign * math.radians(70.0)
            out[f"{side}_elbow_z"] = -sign * math.radians(30.0)
        else:
            out[f"{side}_shoulder_x"] = -sign * math.radians(80.0)
            out[f"{side}_elbow_z"] = -sign * math.radians(10.0)
    return out


def smooth(u: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero slope at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


class _Person:
    """One humanoid's joint addresses and leg geometry, and its poses as qpos rows."""

    def __init__(self, body_name: str):
        self.body = load_body(body_name)
        m = self.body.model
        self.model, self.data = m, mujoco.MjData(m)
        self.q = {m.joint(j).name: int(m.jnt_qposadr[j]) for j in range(m.njnt)}
        pos = {m.body(b).name: m.body_pos[b] for b in range(m.nbody)}
        self.thigh = float(-pos["l_knee"][2])
        self.shank = float(-pos["l_ankle"][2])
        self.hip_y = float(pos["l_hip"][1])
        self.hip_height = float(m.body_pos[m.body("pelvis").id][2])
        self.ankle_height = self.hip_height - self.thigh - self.shank

    def pose(self, root: np.ndarray, yaw: float, pitch: float, joints: dict[str, float]) -> np.ndarray:
        q = self.model.qpos0.copy()
        q[0:3] = root
        # yaw about z, then the pelvis pitched about its own y axis (positive: leaning forward)
        qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        qy = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
        out = np.empty(4)
        mujoco.mju_mulQuat(out, qz, qy)
        q[3:7] = out
        for name, value in joints.items():
            q[self.q[name]] = value
        lo, hi = self.model.jnt_range[1:].T  # a swinging foot may ask past its ankle's range
        adr = self.model.jnt_qposadr[1:]
        q[adr] = np.clip(q[adr], lo, hi)
        return q

    def leg(self, side: str, hip: np.ndarray, ankle: np.ndarray, pitch: float) -> dict[str, float]:
        """Sagittal-plane joint angles putting the ankle at `ankle` (x, z, in the body's heading
        frame) from the hip at `hip`, the foot flat: a two-link chain with the knee forward."""
        d = ankle - hip
        dist = min(float(np.linalg.norm(d)), self.thigh + self.shank - 1e-4)
        alpha = math.atan2(-d[0], -d[1])  # the hip-ankle line's pitch from straight down
        cos_b = (self.thigh**2 + dist**2 - self.shank**2) / (2 * self.thigh * dist)
        thigh = alpha - math.acos(max(-1.0, min(1.0, cos_b)))
        knee = hip + self.thigh * np.array([-math.sin(thigh), -math.cos(thigh)])
        shank = math.atan2(-(ankle - knee)[0], -(ankle - knee)[1])
        return {f"{side}_hip_y": thigh - pitch, f"{side}_knee_y": shank - thigh, f"{side}_ankle_y": -shank}

    def site(self, qpos: np.ndarray, name: str) -> np.ndarray:
        sid = self.model.site(name).id
        return site_poses(self.model, qpos[None], np.array([sid]))[0][0, 0]

    def reach(self, qpos: np.ndarray, targets: dict[str, np.ndarray], iterations: int = 100) -> np.ndarray:
        """The arm joints moved (damped least squares, within their limits) so that the hand
        sites reach `targets` ({site: world position})."""
        m, d = self.model, self.data
        q = qpos.copy()
        for site, target in targets.items():
            side = site[-1]
            joints = [m.joint(f"{side}_{j}").id for j in ARM_JOINTS]
            dofs, adr = m.jnt_dofadr[joints], m.jnt_qposadr[joints]
            lo, hi = m.jnt_range[joints].T
            sid = m.site(site).id
            jac = np.zeros((3, m.nv))
            for _ in range(iterations):
                d.qpos[:] = q
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                err = target - d.site_xpos[sid]
                if np.linalg.norm(err) < 1e-4:
                    break
                mujoco.mj_jacSite(m, d, jac, None, sid)
                J = jac[:, dofs]
                step = J.T @ np.linalg.solve(J @ J.T + 1e-3 * np.eye(3), err)
                step *= min(1.0, 0.2 / max(np.abs(step).max(), 1e-12))  # at most 0.2 rad a joint
                q[adr] = np.clip(q[adr] + step, lo, hi)
        return q


def help_up_pair(
    fps: float = 30.0,
    stance: float = 0.60,
    tempo: float = 1.0,
    name: str = "help_up",
    recipient: str = RECIPIENT,
    supporter: str = SUPPORTER,
) -> tuple[PairMotion, Seat]:
    """The bundled help-up pair at `fps`, and its seat; `stance` (m): how far in front of the
    recipient's ankles the supporter stands; `tempo`: a factor on every phase's duration (the
    variants `help_up_variants` makes, for training on several clips); `recipient`, `supporter`:
    the two bodies (`help_up_roles` puts both roles on one)."""
    rec, sup = _Person(recipient), _Person(supporter)
    phases = {k: v * tempo for k, v in PHASES.items()}
    times = np.arange(0.0, sum(phases.values()), 1.0 / fps)
    edges = np.cumsum([0.0, *phases.values()])
    phase = {k: (times - edges[i]) / phases[k] for i, k in enumerate(phases)}
    # The recipient: ankles planted at x = 0.10, seated with thighs level on the box, then the
    # trunk leans forward and the hips rise over the feet.
    ankle = np.array([0.10, rec.ankle_height])
    thigh_r = float(rec.body.model.geom_size[rec.body.model.geom("l_hip_geom").id][0])
    seat_h = rec.ankle_height + rec.shank - thigh_r - 0.005  # thighs level on it, knees over the ankles
    seated = np.array([ankle[0] + 0.08 - rec.thigh, seat_h + thigh_r - 0.003])  # resting 3 mm into it
    standing = np.array([ankle[0] - 0.02, rec.ankle_height + rec.thigh + rec.shank - 0.01])
    lean, rise = smooth(phase["lean"]), smooth(phase["rise"])
    pitch = np.radians(28.0) * (lean - rise)  # with the spine: the trunk 45 deg forward, hips flexed 118 deg
    hips = seated + np.outer(rise, standing - seated)
    # The hands let go as the supporter steps back, each moving from the grip to hang beside its
    # own body, the recipient's first (lowering both at once would sweep one through the other).
    reach, step = smooth(phase["reach"]), phase["step"]
    release = {rec: smooth(np.clip(step / 0.5, 0.0, 1.0)), sup: smooth(np.clip((step - 0.2) / 0.6, 0.0, 1.0))}
    # The supporter: facing the recipient (yaw 180 deg) a stride away, leaning back while it
    # pulls; then it lets go and steps back 0.35 m, the right foot, then the left.
    stance_x = stance
    pull = np.radians(-8.0) * (lean - smooth(phase["release"]))
    rec_q, sup_q, solutions, held_at = [], [], {}, {}
    arms = {p: [p.q[f"{s}_{j}"] for s in "lr" for j in ARM_JOINTS] for p in (rec, sup)}
    for t in range(len(times)):
        joints = {}
        for side in "lr":
            joints.update(rec.leg(side, hips[t], ankle, pitch[t]))
        joints["spine1_y"] = joints["spine2_y"] = 0.3 * pitch[t]
        r = rec.pose(np.array([hips[t][0], 0.0, hips[t][1]]), 0.0, pitch[t], joints | _arms(False))
        back = 0.35 * smooth(step[t])
        hip = np.array([-0.02, sup.hip_height - 0.015])  # heading frame, forward +x; knees a little soft
        joints = {}
        for k, side in enumerate("rl"):
            u = np.clip(2 * step[t] - k, 0.0, 1.0)
            foot = np.array([back - 0.35 * smooth(u), sup.ankle_height + 0.06 * math.sin(math.pi * u)])
            joints.update(sup.leg(side, hip, foot, pull[t]))
        q = sup.pose(np.array([stance_x + back, 0.0, hip[1]]), math.pi, pull[t], joints | _arms(False))
        # Where the hands meet: half-way between the two pairs of shoulders, a little lower; the
        # supporter's hand on the recipient's, from above. Letting go, each hand moves from there
        # to hang beside its own body.
        targets_r, targets_s = {}, {}
        for side in "lr":
            other = "r" if side == "l" else "l"
            mine, theirs = rec.site(r, f"mimic_shoulder_{side}"), sup.site(q, f"mimic_shoulder_{other}")
            meet = 0.5 * (mine + theirs) - [0.0, 0.0, 0.15]
            if step[t] <= 0:  # where the hands are when the supporter begins to step back
                held_at[side] = meet
            meet = held_at[side]
            for person, shoulder, targets, site, gap in (
                (rec, mine, targets_r, side, -1),
                (sup, theirs, targets_s, other, 1),
            ):
                rest = shoulder + [0.0, 0.10 * np.sign(shoulder[1]), -0.55]
                grip = meet + [0.0, 0.0, gap * HAND_GAP / 2]
                w = release[person][t]
                targets[f"mimic_fingers_{site}"] = (1 - w) * grip + w * rest
        hold = reach[t]
        for person, pose, targets, out in ((rec, r, targets_r, rec_q), (sup, q, targets_s, sup_q)):
            start = pose.copy()
            warm = solutions.get(person)  # last frame's solved arms, or arms forward for the first
            forward = person.pose(pose[:3], 0.0, 0.0, _arms(True))
            start[arms[person]] = (warm if warm is not None else forward)[arms[person]]
            solved = person.reach(start, targets)
            solutions[person] = solved
            pose[arms[person]] = hold * solved[arms[person]] + (1 - hold) * pose[arms[person]]
            out.append(pose)
    rec_q, sup_q = np.array(rec_q), np.array(sup_q)
    motions = {
        role: Motion.from_poses(person.body, q, fps, {"name": f"{name}/{role}", "role": role})
        for role, person, q in (("supporter", sup, sup_q), ("recipient", rec, rec_q))
    }
    # Hands together from the end of the reach until they let go; the thighs on the box
    # until a quarter of the way into the rise (the seat is not a person: its lift-off time is in
    # the metadata).
    held = (times >= edges[1]) & (times < edges[5])
    names = ["supporter/hand_r-recipient/hand_l", "supporter/hand_l-recipient/hand_r"]
    seat = Seat(height=seat_h, x_min=seated[0] - 0.25, x_max=seated[0] + 0.15)
    meta = {
        "name": name,
        "stance_m": stance,
        "tempo": tempo,
        "seat": seat.as_metadata(),
        "seat_lift_off_s": float(edges[2] + 0.25 * phases["rise"]),
        "generated_by": "biomimic.motion.help_up",
    }
    return PairMotion(motions, names, np.stack([held, held], axis=1), meta), seat


def variant_settings(count: int, seed: int = 0) -> list[tuple[float, float, str]]:
    """(stance, tempo, name) of `count` variants: the supporter 0.55 to 0.65 m away, the phases
    0.85 to 1.2 times as long."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        stance, tempo = float(rng.uniform(0.55, 0.65)), float(rng.uniform(0.85, 1.2))
        out.append((round(stance, 3), round(tempo, 3), f"help_up_{k:02d}"))
    return out


def help_up_variants(count: int, seed: int = 0, fps: float = 30.0) -> list[PairMotion]:
    """`count` help-up pairs of `variant_settings` (the same two people and seat, so they share
    one scene)."""
    return [help_up_pair(fps, stance, tempo, name)[0] for stance, tempo, name in variant_settings(count, seed)]


def help_up_roles(
    body: str = "humanoid", fps: float = 30.0, stance: float = 0.60, tempo: float = 1.0, name: str = "help_up"
) -> list[Motion]:
    """Each role of the help-up alone on `body`, for a single-person prior (a motion library is
    one body, and the pair's two people are sized apart): the recipient rising from its box by
    itself (the seat in its metadata), the supporter's motion without a partner."""
    pair, seat = help_up_pair(fps, stance, tempo, name, recipient=body, supporter=body)
    out = []
    for role, motion in pair.motions.items():
        meta = dict(motion.metadata, name=f"{name}_{role}_alone", stance_m=stance, tempo=tempo)
        meta["generated_by"] = "biomimic.motion.help_up"
        if role == "recipient":
            meta["seat"] = seat.as_metadata()
        out.append(dataclasses.replace(motion, metadata=meta))
    return out


def write_roles_library(folder: Path, body: str = "humanoid", variants: int = 0, seed: int = 0) -> list[Path]:
    """`help_up_roles` as a motion library (every clip in the train split): of the bundled pair,
    or of `variants` of `variant_settings` (clips a prior trained on the bundled one has not seen)."""
    settings = variant_settings(variants, seed) if variants else [(0.60, 1.0, "help_up")]
    rows = []
    for motion in (m for stance, tempo, name in settings for m in help_up_roles(body, 30.0, stance, tempo, name)):
        name = motion.metadata["name"]
        motion.save(Path(folder) / f"{name}.npz")
        rows.append({"clip": name, "file": f"{name}.npz", "frames": motion.num_frames, "flagged": False, "reasons": ""})
    write_library(Path(folder), body, rows, test_fraction=0.0)
    return [Path(folder) / r["file"] for r in rows]
