"""Body parts inside each other: measured on every retargeted clip and kept out by the IK when
asked (the bundled arm clips had the right arm up to 6 cm inside the thorax, a pose no simulated
arm reaches, and the policy's elbow and hand error stayed 10-14 cm there)."""

import numpy as np
import pytest

from biomimic.bodies import load_body
from biomimic.motion.kinematics import deepest_self_penetration, self_collision_pairs
from biomimic.motion.markers import MarkerSet
from biomimic.motion.retarget import RetargetConfig, Retargeter


def _crossed_legs(model, frames: int) -> np.ndarray:
    """From standing to the left thigh swung 0.5 rad across the right one."""
    q = np.repeat(model.qpos0[None], frames, axis=0)
    q[:, model.jnt_qposadr[model.joint("l_hip_x").id]] = np.linspace(0.0, -0.5, frames)
    return q


def test_the_pairs_are_those_the_simulation_collides():
    model = load_body("bimanual").model  # MyoSuite's arms collide through explicit <pair>s
    pairs = {(model.geom(a).name, model.geom(b).name): depth for a, b, depth in self_collision_pairs(model)}
    assert len(pairs) == model.npair
    assert pairs[("thorax_coll1", "humerus_r_coll")] == pytest.approx(0.0215, abs=5e-4)  # by design
    assert pairs[("thorax_coll2", "radius_r_coll")] == 0.0
    humanoid = load_body("humanoid").model
    for a, b, _ in self_collision_pairs(humanoid):
        ba, bb = humanoid.geom_bodyid[a], humanoid.geom_bodyid[b]
        assert 0 not in (ba, bb) and humanoid.body_parentid[ba] != bb and humanoid.body_parentid[bb] != ba


def test_crossed_legs_are_measured():
    model = load_body("humanoid").model
    pairs = self_collision_pairs(model)
    q = _crossed_legs(model, 2)
    assert deepest_self_penetration(model, q[:1], pairs) == 0.0
    assert deepest_self_penetration(model, q[1:], pairs) > 0.03


@pytest.mark.parametrize("avoid", [False, True])
def test_the_arm_transfer_keeps_the_arm_out_of_the_trunk_when_asked(avoid):
    """Frames of CMU's get-up (subject 111, seated, arms low) carried onto MyoBimanualArm, the
    right elbow and hand targets drawn 16 cm towards the other shoulder over the window (the
    humanoid's first retarget of this clip put them 5-6 cm into the thorax; the retarget with the
    capture's pelvis tilt does not): the IK follows them into the thorax, and the report flags it;
    with the collision limit the IK stops the arm at the thorax."""
    from importlib.resources import files

    from biomimic.motion.arm_transfer import ARM_ORIENTATION_COST, ARM_SMOOTHING_COST, arms_onto_fixed_trunk
    from biomimic.motion.motion import Motion

    body = load_body("bimanual")
    source = Motion.load(files("biomimic.motion.data") / "humanoid_cmu" / "111_10.npz")
    full = arms_onto_fixed_trunk(source, body)
    pos = full.positions[:40].copy()
    site = {n: k for k, n in enumerate(full.names)}
    inwards = pos[:, site["mimic_shoulder_l"]] - pos[:, site["mimic_shoulder_r"]]
    inwards *= np.linspace(0.0, 0.16, 40)[:, None] / np.linalg.norm(inwards, axis=1, keepdims=True)
    for name in ("mimic_elbow_r", "mimic_hand_r"):  # from none at the calibration frame (0), so no offset takes it
        pos[:, site[name]] += inwards
    window = MarkerSet(full.fps, full.names, pos, full.rotations[:40])
    cfg = RetargetConfig(
        fit_scale=False,
        orientation_cost=ARM_ORIENTATION_COST,
        smoothing_cost=ARM_SMOOTHING_COST,
        avoid_self_collision=avoid,
    )
    motion = Retargeter(body, cfg).retarget(window, name="111_10")
    depth = motion.metadata["quality"]["max_self_penetration_m"]
    if avoid:
        assert depth < 0.015
    else:  # the IK follows the sites into the trunk, and the report flags it
        assert depth > 0.04 and "max_self_penetration_m" in " ".join(motion.metadata["quality"]["reasons"])
