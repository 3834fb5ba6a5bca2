"""A PD-controlled humanoid with the SMPL kinematic tree, generated from a person's height and
mass: no SMPL-derived asset (the SMPL licence forbids shipping one), only published
anthropometric tables.

- Segment lengths, masses, centre-of-mass positions and radii of gyration: de Leva P. (1996),
  "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9),
  1223-1230, Table 4 (male and female columns), scaled from its reference subjects' stature.
- Widths the segment table does not give (hip and shoulder breadth, ankle height, foot width,
  hand length): Drillis R., Contini R. (1966), "Body segment parameters", Report 1166-03,
  New York University, as fractions of height (reproduced in Winter D. A., "Biomechanics and
  Motor Control of Human Movement", Fig. 4.1).

24 bodies in SMPL order (pelvis, hips, knees, ankles, toes, three spine links, neck, head,
collars, shoulders, elbows, wrists, hands), a free root and three hinges (x forward, y left,
z up) at every other joint: 69 DoF. A T-pose at qpos0 facing +x. Each hinge has a position
actuator (PD at every physics step, `gain * (target - q) - gain * damping_ratio * qdot`, the
torque capped per joint group), so an impaired person is a scaling of gains and torque limits
(`sim.base.DynamicsScales`), not another model. Choices the tables leave open (how the foot,
hand, trunk and head-neck masses split over SMPL's finer bodies, joint ranges, gains) are named
constants below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from biomimic.errors import ConfigError


@dataclass(frozen=True)
class Segment:
    """One row of de Leva (1996) Table 4: length (mm) between its endpoints, mass (% of body
    mass), centre of mass (% of the length from the first endpoint), radii of gyration (% of the
    length) about the sagittal, transverse and longitudinal axes."""

    length_mm: float
    mass_pct: float
    com_pct: float
    r_sagittal: float
    r_transverse: float
    r_longitudinal: float


# Endpoints (de Leva's): head VERT-CERV (vertex to cervicale), upper trunk CERV-XYPH (to the
# xiphoid), middle trunk XYPH-OMPH (to the omphalion), lower trunk OMPH-MIDH (to the mid-point
# of the hip joint centres), upper arm SJC-EJC, forearm EJC-WJC, hand WJC-MET3 (third
# metacarpal head), thigh HJC-KJC, shank KJC-LMAL (lateral malleolus), foot HEEL-TTIP.
DE_LEVA = {
    "male": {
        "head": Segment(242.9, 6.94, 50.02, 30.3, 31.5, 26.1),
        "upper_trunk": Segment(242.1, 15.96, 50.66, 50.5, 32.0, 46.5),
        "middle_trunk": Segment(215.5, 16.33, 45.02, 48.2, 38.3, 46.8),
        "lower_trunk": Segment(145.7, 11.17, 61.15, 61.5, 55.1, 58.7),
        "upper_arm": Segment(281.7, 2.71, 57.72, 28.5, 26.9, 15.8),
        "forearm": Segment(268.9, 1.62, 45.74, 27.6, 26.5, 12.1),
        "hand": Segment(86.2, 0.61, 79.00, 62.8, 51.3, 40.1),
        "thigh": Segment(422.2, 14.16, 40.95, 32.9, 32.9, 14.9),
        "shank": Segment(434.0, 4.33, 44.59, 25.5, 24.9, 10.3),
        "foot": Segment(258.1, 1.37, 44.15, 25.7, 24.5, 12.4),
    },
    "female": {
        "head": Segment(243.7, 6.68, 48.41, 27.1, 29.5, 26.1),
        "upper_trunk": Segment(228.0, 15.45, 50.50, 46.6, 31.4, 44.9),
        "middle_trunk": Segment(205.3, 14.65, 45.12, 43.3, 35.4, 41.5),
        "lower_trunk": Segment(181.5, 12.47, 49.20, 43.3, 40.2, 44.4),
        "upper_arm": Segment(275.1, 2.55, 57.54, 27.8, 26.0, 14.8),
        "forearm": Segment(264.3, 1.38, 45.59, 26.1, 25.7, 9.4),
        "hand": Segment(78.0, 0.56, 74.74, 53.1, 45.4, 33.5),
        "thigh": Segment(368.5, 14.78, 36.12, 36.9, 36.4, 16.2),
        "shank": Segment(432.3, 4.81, 44.16, 27.1, 26.7, 9.3),
        "foot": Segment(228.3, 1.29, 40.14, 29.9, 27.9, 13.9),
    },
}
REFERENCE_STATURE_M = {"male": 1.741, "female": 1.735}  # de Leva's reference subjects
# Drillis & Contini (1966), fractions of height.
HIP_BREADTH, SHOULDER_BREADTH, ANKLE_HEIGHT, FOOT_WIDTH, HAND_LENGTH = 0.191, 0.259, 0.039, 0.055, 0.108

# How a de Leva segment's mass splits over SMPL's finer bodies (choices, not table values).
SPLITS = {
    "middle_trunk": {"spine1": 0.5, "spine2": 0.5},
    "upper_trunk": {"spine3": 0.8, "collar": 0.1},  # and 0.1 for the other collar
    "head": {"neck": 0.2, "head": 0.8},
    "foot": {"ankle": 0.8, "toe": 0.2},
    "hand": {"wrist": 0.75, "hand": 0.25},
}
HIP_JOINT_SPACING = 0.5  # hip joint centres apart by this fraction of the hip breadth
SHOULDER_INSET = 0.04  # m (at reference stature) from the acromion to the shoulder joint centre
NECK_SHARE = 0.25  # of the head-neck length (CERV to VERT) below the head joint
HEEL, MTP, TOE_TIP = -0.22, 0.52, 0.78  # along the foot from the ankle, fractions of its length
CAPSULE_FILL = 0.75  # collision capsule radius, as a fraction of an equal-volume cylinder's

SMPL_BODIES = (
    "pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2", "l_ankle", "r_ankle", "spine3",
    "l_toe", "r_toe", "neck", "l_collar", "r_collar", "head", "l_shoulder", "r_shoulder", "l_elbow",
    "r_elbow", "l_wrist", "r_wrist", "l_hand", "r_hand",
)  # fmt: skip
PARENT = {
    "l_hip": "pelvis", "r_hip": "pelvis", "spine1": "pelvis", "l_knee": "l_hip", "r_knee": "r_hip",
    "spine2": "spine1", "l_ankle": "l_knee", "r_ankle": "r_knee", "spine3": "spine2", "l_toe": "l_ankle",
    "r_toe": "r_ankle", "neck": "spine3", "l_collar": "spine3", "r_collar": "spine3", "head": "neck",
    "l_shoulder": "l_collar", "r_shoulder": "r_collar", "l_elbow": "l_shoulder", "r_elbow": "r_shoulder",
    "l_wrist": "l_elbow", "r_wrist": "r_elbow", "l_hand": "l_wrist", "r_hand": "r_wrist",
}  # fmt: skip


@dataclass(frozen=True)
class JointGroup:
    """PD settings and ranges of one group of joints (degrees; ranges for the left side, the
    right side mirrored: x and z ranges negated and swapped, y kept)."""

    joints: tuple[str, ...]  # SMPL joint names without side (e.g. "hip")
    gain: float  # N m / rad
    torque: float  # N m, the cap on each hinge's actuator
    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]


# Gains and caps after the PHC humanoid's per-joint PD settings (Luo et al. 2023, public code),
# rounded into groups; ranges from normal adult ranges of motion (hip flexion to 120 deg, knee to
# 145 deg, shoulder elevation to 180 deg) with the two minor axes of hinge-like joints held small.
JOINT_GROUPS = {
    "hips": JointGroup(("hip",), 800.0, 300.0, (-30.0, 45.0), (-120.0, 30.0), (-45.0, 45.0)),
    "knees": JointGroup(("knee",), 800.0, 300.0, (-10.0, 10.0), (0.0, 145.0), (-10.0, 10.0)),
    "ankles": JointGroup(("ankle",), 800.0, 200.0, (-25.0, 25.0), (-30.0, 50.0), (-20.0, 20.0)),
    "toes": JointGroup(("toe",), 500.0, 50.0, (-10.0, 10.0), (-45.0, 30.0), (-10.0, 10.0)),
    "trunk": JointGroup(("spine1", "spine2", "spine3"), 1000.0, 300.0, (-25.0, 25.0), (-25.0, 45.0), (-30.0, 30.0)),
    "neck": JointGroup(("neck", "head"), 500.0, 50.0, (-30.0, 30.0), (-40.0, 40.0), (-50.0, 50.0)),
    "collars": JointGroup(("collar",), 500.0, 100.0, (-15.0, 15.0), (-15.0, 15.0), (-15.0, 15.0)),
    "shoulders": JointGroup(("shoulder",), 500.0, 150.0, (-90.0, 90.0), (-90.0, 90.0), (-120.0, 60.0)),
    "elbows": JointGroup(("elbow",), 500.0, 100.0, (-5.0, 5.0), (-80.0, 80.0), (-150.0, 0.0)),
    "wrists": JointGroup(("wrist",), 300.0, 50.0, (-60.0, 60.0), (-30.0, 30.0), (-30.0, 30.0)),
    "hands": JointGroup(("hand",), 100.0, 20.0, (-30.0, 30.0), (-30.0, 30.0), (-30.0, 30.0)),
}
DAMPING_RATIO = 0.1  # kd = 0.1 kp (s), as PHC
TIMESTEP = 1.0 / 480.0  # s; 16 physics steps per 30 Hz control step
CONTROL_HZ = 30.0
TOUCH_SITES = ("foot", "toe", "hand", "wrist", "elbow", "forearm")


@dataclass(frozen=True)
class HumanoidSize:
    height: float = 1.75  # m
    mass: float = 70.0  # kg
    sex: str = "male"  # which de Leva column

    def check(self) -> None:
        if self.sex not in DE_LEVA:
            raise ConfigError(f"humanoid sex must be one of {sorted(DE_LEVA)} (de Leva's columns), got {self.sex!r}")
        if not (1.0 <= self.height <= 2.3 and 20.0 <= self.mass <= 250.0):
            raise ConfigError(f"humanoid height must be 1.0-2.3 m and mass 20-250 kg, got {self.height}, {self.mass}")

    @staticmethod
    def parse(text: str) -> HumanoidSize:
        """'height=1.62,mass=55,sex=female' (any subset), as in the body name 'humanoid:...'."""
        fields = {}
        for item in filter(None, text.split(",")):
            key, _, value = item.partition("=")
            if key not in ("height", "mass", "sex") or not value:
                raise ConfigError(f"humanoid settings are height=M,mass=KG,sex=male|female; got {item!r}")
            fields[key] = value if key == "sex" else float(value)
        size = HumanoidSize(**fields)
        size.check()
        return size


def segment_table(size: HumanoidSize) -> dict[str, dict[str, float]]:
    """Each de Leva segment for this person: length (m), mass (kg), centre of mass (m from its
    first endpoint) and radii of gyration (m)."""
    scale = size.height / REFERENCE_STATURE_M[size.sex]
    table = DE_LEVA[size.sex]
    # The table's percentages are rounded (the female column sums to 99.99 %): normalized, so the
    # body weighs what it was asked to.
    doubled = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")
    total = sum(seg.mass_pct * (2 if name in doubled else 1) for name, seg in table.items())
    out = {}
    for name, seg in table.items():
        length = seg.length_mm / 1000.0 * scale
        out[name] = {
            "length": length,
            "mass": seg.mass_pct / total * size.mass,
            "com": seg.com_pct / 100.0 * length,
            "r_sagittal": seg.r_sagittal / 100.0 * length,
            "r_transverse": seg.r_transverse / 100.0 * length,
            "r_longitudinal": seg.r_longitudinal / 100.0 * length,
        }
    return out


def _body_parts(size: HumanoidSize) -> dict[str, dict]:
    """Every SMPL body: its joint position (world, T-pose), mass, centre of mass (world) and
    diagonal inertia (about x, y, z), and a collision capsule or box."""
    seg = segment_table(size)
    h = size.height
    scale = h / REFERENCE_STATURE_M[size.sex]
    ankle_h = ANKLE_HEIGHT * h
    # The vertical chain, ankle to vertex, scaled onto the stature (de Leva's endpoints are not
    # collinear, so their lengths add up to a little more than the standing height).
    chain = [ankle_h, seg["shank"]["length"], seg["thigh"]["length"], seg["lower_trunk"]["length"]]
    chain += [seg["middle_trunk"]["length"], seg["upper_trunk"]["length"], seg["head"]["length"]]
    fit = h / sum(chain)
    z_ankle = ankle_h * fit
    z_knee = z_ankle + seg["shank"]["length"] * fit
    z_hip = z_knee + seg["thigh"]["length"] * fit
    z_omph = z_hip + seg["lower_trunk"]["length"] * fit
    z_xyph = z_omph + seg["middle_trunk"]["length"] * fit
    z_cerv = z_xyph + seg["upper_trunk"]["length"] * fit
    z_vert = z_cerv + seg["head"]["length"] * fit
    hip_y = 0.5 * HIP_JOINT_SPACING * HIP_BREADTH * h
    shoulder_y = 0.5 * SHOULDER_BREADTH * h - SHOULDER_INSET * scale
    z_shoulder = z_cerv - 0.05 * scale
    upper_arm, forearm, palm = (seg[k]["length"] for k in ("upper_arm", "forearm", "hand"))
    fingers = max(HAND_LENGTH * h - palm, 0.3 * palm)
    foot = seg["foot"]["length"]
    parts: dict[str, dict] = {}

    def add(name, joint, mass, com, radii, geom):
        parts[name] = {"joint": np.array(joint), "mass": mass, "com": np.array(com), "inertia": radii, "geom": geom}

    def inertia(mass, rx, ry, rz):
        return np.array([mass * rx**2, mass * ry**2, mass * rz**2])

    def capsule(a, b, mass, fill=CAPSULE_FILL):
        length = float(np.linalg.norm(np.subtract(b, a)))
        radius = fill * math.sqrt(mass / (1000.0 * math.pi * max(length, 1e-3)))
        return ("capsule", np.array(a), np.array(b), radius)

    trunk_w = 0.5 * HIP_BREADTH * h
    # Trunk: de Leva's trunk centres of mass lie below each segment's upper endpoint.
    lt, mt, ut, hd = (seg[k] for k in ("lower_trunk", "middle_trunk", "upper_trunk", "head"))
    add(
        "pelvis",
        [0, 0, z_hip],
        lt["mass"],
        [0, 0, z_omph - lt["com"] * fit],
        inertia(lt["mass"], lt["r_transverse"], lt["r_sagittal"], lt["r_longitudinal"]),
        capsule([0, -0.6 * trunk_w, z_hip + 0.03 * scale], [0, 0.6 * trunk_w, z_hip + 0.03 * scale], lt["mass"]),
    )
    z_mid = 0.5 * (z_omph + z_xyph)
    for name, lo, hi in (("spine1", z_omph, z_mid), ("spine2", z_mid, z_xyph)):
        m = SPLITS["middle_trunk"][name] * mt["mass"]
        half = 0.5 * (hi - lo)
        add(
            name,
            [0, 0, lo],
            m,
            [0, 0, lo + half],
            inertia(m, mt["r_transverse"], mt["r_sagittal"], mt["r_longitudinal"]),  # each half as the whole
            capsule([0, -0.55 * trunk_w, lo + half], [0, 0.55 * trunk_w, lo + half], m),
        )
    m = SPLITS["upper_trunk"]["spine3"] * ut["mass"]
    add(
        "spine3",
        [0, 0, z_xyph],
        m,
        [0, 0, z_cerv - ut["com"] * fit],
        inertia(m, ut["r_transverse"], ut["r_sagittal"], ut["r_longitudinal"]),
        capsule(
            [0, -0.6 * trunk_w, z_xyph + 0.55 * (z_cerv - z_xyph)],
            [0, 0.6 * trunk_w, z_xyph + 0.55 * (z_cerv - z_xyph)],
            m,
        ),
    )
    z_head = z_cerv + NECK_SHARE * (z_vert - z_cerv)
    m = SPLITS["head"]["neck"] * hd["mass"]
    add(
        "neck",
        [0, 0, z_cerv],
        m,
        [0, 0, 0.5 * (z_cerv + z_head)],
        inertia(m, 0.3 * (z_head - z_cerv), 0.3 * (z_head - z_cerv), 0.3 * (z_head - z_cerv)),
        capsule([0, 0, z_cerv + 0.02 * scale], [0, 0, z_head], m, fill=0.5),
    )
    m = SPLITS["head"]["head"] * hd["mass"]
    head_r = 0.5 * (z_vert - z_head) * 0.95
    add(
        "head",
        [0, 0, z_head],
        m,
        [0, 0, z_vert - hd["com"] * fit],
        inertia(m, hd["r_transverse"], hd["r_sagittal"], hd["r_longitudinal"]),
        ("sphere", np.array([0.01 * scale, 0, z_vert - head_r]), None, head_r),
    )
    for side, sign in (("l", 1.0), ("r", -1.0)):
        # Legs.
        ft = seg["foot"]
        legs = (
            (f"{side}_hip", seg["thigh"], z_hip, z_knee, 0.05),
            (f"{side}_knee", seg["shank"], z_knee, z_ankle, 0.03),
        )
        for body, limb, top, bottom, inset in legs:
            add(
                body,
                [0, sign * hip_y, top],
                limb["mass"],
                [0, sign * hip_y, top - limb["com"] * fit],
                inertia(limb["mass"], limb["r_transverse"], limb["r_sagittal"], limb["r_longitudinal"]),
                capsule([0, sign * hip_y, top - inset * scale], [0, sign * hip_y, bottom + 0.03 * scale], limb["mass"]),
            )
        width = FOOT_WIDTH * h
        rear = SPLITS["foot"]["ankle"] * ft["mass"]
        rear_len = (MTP - HEEL) * foot
        add(
            f"{side}_ankle",
            [0, sign * hip_y, z_ankle],
            rear,
            [HEEL * foot + ft["com"] * foot * (MTP - HEEL) / (TOE_TIP - HEEL), sign * hip_y, 0.5 * z_ankle],
            inertia(
                rear,
                ft["r_longitudinal"] * rear_len / foot,
                ft["r_sagittal"] * rear_len / foot,
                ft["r_transverse"] * rear_len / foot,
            ),
            (
                "box",
                np.array([(HEEL + MTP) / 2 * foot, sign * hip_y, 0.5 * z_ankle]),
                np.array([rear_len / 2, width / 2, 0.5 * z_ankle]),
                None,
            ),
        )
        toe = SPLITS["foot"]["toe"] * ft["mass"]
        toe_len = (TOE_TIP - MTP) * foot
        toe_h = 0.3 * z_ankle
        add(
            f"{side}_toe",
            [MTP * foot, sign * hip_y, toe_h],
            toe,
            [(MTP + TOE_TIP) / 2 * foot, sign * hip_y, toe_h],
            inertia(toe, 0.3 * toe_len, 0.3 * toe_len, 0.3 * toe_len),
            (
                "box",
                np.array([(MTP + TOE_TIP) / 2 * foot, sign * hip_y, toe_h]),
                np.array([toe_len / 2, width / 2, toe_h]),
                None,
            ),
        )
        # Arms, along +-y in the T-pose.
        ua, fa, hn = seg["upper_arm"], seg["forearm"], seg["hand"]
        y_collar, y_elbow = 0.03 * scale, shoulder_y + upper_arm
        y_wrist, y_met = y_elbow + forearm, y_elbow + forearm + palm
        m = SPLITS["upper_trunk"]["collar"] * ut["mass"]
        add(
            f"{side}_collar",
            [0, sign * y_collar, z_shoulder - 0.01 * scale],
            m,
            [0, sign * 0.5 * (y_collar + shoulder_y), z_shoulder],
            inertia(m, 0.2 * shoulder_y, 0.1 * shoulder_y, 0.2 * shoulder_y),
            capsule(
                [0, sign * (y_collar + 0.06 * scale), z_shoulder],
                [0, sign * (shoulder_y - 0.04 * scale), z_shoulder],
                m,
                fill=0.6,
            ),
        )
        for body, limb, start, end in (
            (f"{side}_shoulder", ua, shoulder_y, y_elbow),
            (f"{side}_elbow", fa, y_elbow, y_wrist),
        ):
            add(
                body,
                [0, sign * start, z_shoulder],
                limb["mass"],
                [0, sign * (start + limb["com"]), z_shoulder],
                inertia(limb["mass"], limb["r_sagittal"], limb["r_longitudinal"], limb["r_transverse"]),
                capsule(
                    [0, sign * (start + 0.02 * scale), z_shoulder],
                    [0, sign * (end - 0.02 * scale), z_shoulder],
                    limb["mass"],
                ),
            )
        m = SPLITS["hand"]["wrist"] * hn["mass"]
        add(
            f"{side}_wrist",
            [0, sign * y_wrist, z_shoulder],
            m,
            [0, sign * (y_wrist + hn["com"]), z_shoulder],
            inertia(m, hn["r_sagittal"], hn["r_longitudinal"], hn["r_transverse"]),
            (
                "box",
                np.array([0, sign * (y_wrist + palm / 2), z_shoulder]),
                np.array([0.04 * scale, palm / 2, 0.015 * scale]),
                None,
            ),
        )
        m = SPLITS["hand"]["hand"] * hn["mass"]
        add(
            f"{side}_hand",
            [0, sign * y_met, z_shoulder],
            m,
            [0, sign * (y_met + fingers / 2), z_shoulder],
            inertia(m, 0.3 * fingers, 0.15 * fingers, 0.3 * fingers),
            (
                "box",
                np.array([0, sign * (y_met + fingers / 2), z_shoulder]),
                np.array([0.04 * scale, fingers / 2, 0.012 * scale]),
                None,
            ),
        )
    return parts


def joint_group(body: str) -> str:
    base = body.split("_", 1)[1] if body[:2] in ("l_", "r_") else body
    for name, group in JOINT_GROUPS.items():
        if base in group.joints:
            return name
    raise KeyError(body)


def _range(body: str, axis: str) -> tuple[float, float]:
    lo, hi = getattr(JOINT_GROUPS[joint_group(body)], axis)
    if body.startswith("r_") and axis in "xz":  # the mirror image of the left side
        lo, hi = -hi, -lo
    return math.radians(lo), math.radians(hi)


# Pairs of bodies that touch in the T-pose without being parent and child (MuJoCo filters those).
_RESTING_PAIRS = (
    ("pelvis", "spine2"), ("spine1", "spine3"), ("spine2", "neck"), ("spine2", "l_collar"), ("spine2", "r_collar"),
    ("l_collar", "r_collar"), ("l_collar", "neck"), ("r_collar", "neck"), ("spine3", "l_shoulder"),
    ("spine3", "r_shoulder"), ("spine3", "head"), ("l_collar", "head"), ("r_collar", "head"),
    ("l_ankle", "l_knee"), ("r_ankle", "r_knee"), ("l_toe", "l_knee"), ("r_toe", "r_knee"), ("pelvis", "l_knee"),
    ("pelvis", "r_knee"), ("spine1", "l_hip"), ("spine1", "r_hip"), ("l_elbow", "l_collar"),
    ("r_elbow", "r_collar"), ("l_hand", "l_elbow"), ("r_hand", "r_elbow"),
)  # fmt: skip


def build_humanoid(size: HumanoidSize = HumanoidSize()) -> mujoco.MjSpec:
    """The humanoid of this size as an MjSpec (no floor: the scene adds it)."""
    size.check()
    parts = _body_parts(size)
    spec = mujoco.MjSpec()
    spec.modelname = "humanoid"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.degree = False  # ranges below are radians
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.iterations = 50
    bodies = {}
    for name in SMPL_BODIES:
        part = parts[name]
        parent = spec.worldbody if name == "pelvis" else bodies[PARENT[name]]
        origin = part["joint"] - (np.zeros(3) if name == "pelvis" else parts[PARENT[name]]["joint"])
        body = parent.add_body(name=name, pos=origin.tolist())
        body.mass = float(part["mass"])
        body.ipos = (part["com"] - part["joint"]).tolist()
        body.inertia = part["inertia"].tolist()
        bodies[name] = body
        if name == "pelvis":
            body.add_freejoint(name="root")
        else:
            for axis, vec in zip("xyz", np.eye(3), strict=True):
                body.add_joint(
                    name=f"{name}_{axis}",
                    type=mujoco.mjtJoint.mjJNT_HINGE,
                    axis=vec.tolist(),
                    range=list(_range(name, axis)),
                    limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                    armature=0.02,
                    damping=1.0,
                )
        kind, a, b, r = part["geom"]
        local = lambda p, j=part["joint"]: (np.asarray(p) - j).tolist()  # noqa: E731
        common = {"name": f"{name}_geom", "rgba": [0.8, 0.6, 0.5, 1.0], "friction": [1.0, 0.005, 0.0001]}
        if kind == "capsule":
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=local(a) + local(b), size=[r, 0, 0], **common)
        elif kind == "sphere":
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=local(a), size=[r, 0, 0], **common)
        else:
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=local(a), size=b.tolist(), **common)
        _add_touch_site(spec, body, name, kind, a, b, r, part["joint"])
    for first, second in _RESTING_PAIRS:
        spec.add_exclude(bodyname1=first, bodyname2=second)
    for name in SMPL_BODIES[1:]:
        group = JOINT_GROUPS[joint_group(name)]
        for axis in "xyz":
            joint = f"{name}_{axis}"
            lo, hi = _range(name, axis)
            act = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.gainprm[0] = group.gain
            act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            act.biasprm[:3] = [0.0, -group.gain, -DAMPING_RATIO * group.gain]
            act.ctrlrange = [lo, hi]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-group.torque, group.torque]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    return spec


def _add_touch_site(spec, body, name, kind, a, b, r, joint) -> None:
    """A touch sensor around the geom of the bodies that meet a partner or the ground."""
    base = name.split("_", 1)[1] if name[:2] in ("l_", "r_") else name
    kinds = {"ankle": "foot", "toe": "toe", "wrist": "wrist", "hand": "hand"}
    targets = [kinds[base]] if base in kinds else []
    if base == "elbow":  # the forearm's body carries both the elbow and the forearm shaft
        targets = ["elbow", "forearm"]
    for target in targets:
        site = {"name": f"{name[:2]}{target}_touch", "group": 3, "rgba": [0.2, 0.4, 0.9, 0.3]}
        if kind == "box":
            body.add_site(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=(np.asarray(a) - joint).tolist(),
                size=(np.asarray(b) + 0.01).tolist(),
                **site,
            )
        else:
            a, b = np.asarray(a) - joint, np.asarray(b) - joint
            if target == "elbow":  # the forearm's first fifth, around the joint
                a, b = a - 0.05 * (b - a), a + 0.2 * (b - a)
            elif target == "forearm":
                a = a + 0.2 * (b - a)
            body.add_site(
                type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=a.tolist() + b.tolist(), size=[r + 0.01, 0, 0], **site
            )
        spec.add_sensor(
            name=site["name"],
            type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=site["name"],
        )


# Tracked sites at the joint centres, named as on the other bodies where the limb is the same
# (`mimic_knee_r`: the site maps of motion/site_maps.py then drive it), the first the root.
_SITE_KEYS = {
    "pelvis": "pelvis", "spine1": "spine1", "spine2": "spine2", "spine3": "torso", "neck": "neck", "head": "head",
    "hip": "hip", "knee": "knee", "ankle": "ankle", "toe": "toe", "collar": "collar", "shoulder": "shoulder",
    "elbow": "elbow", "wrist": "hand", "hand": "fingers",
}  # fmt: skip


def _site_name(body: str) -> str:
    if body[:2] in ("l_", "r_"):
        return f"mimic_{_SITE_KEYS[body[2:]]}_{body[0]}"
    return f"mimic_{_SITE_KEYS[body]}"


MIMIC_SITES = tuple((_site_name(name), name) for name in SMPL_BODIES)
FOOT_SENSORS = ("l_foot_touch", "l_toe_touch", "r_foot_touch", "r_toe_touch")
