"""The arms of a whole-body motion onto `bimanual`'s fixed trunk: what the trunk sees, whatever
the person's place, heading and lean; and the bundled CMU arm library that results."""

import json

import mujoco
import numpy as np
import pytest

from biomimic.bodies import load_body
from biomimic.errors import MotionFormatError
from biomimic.motion.arm_transfer import ARM_SITES, arms_onto_fixed_trunk
from biomimic.motion.library import bundled_motion_path, load_motion
from biomimic.motion.motion import Motion


def _humanoid_motion(qpos: np.ndarray) -> Motion:
    return Motion.from_poses(load_body("humanoid"), qpos, 30.0, {"name": "test"})


def test_the_arms_are_seen_from_the_trunk_wherever_the_person_stands():
    humanoid, bimanual = load_body("humanoid"), load_body("bimanual")
    m = humanoid.model
    still = np.tile(m.qpos0, (4, 1))
    still[:, m.joint("r_shoulder_z").qposadr[0]] = np.linspace(0.0, 1.2, 4)  # the right arm swings round
    moved = still.copy()
    moved[:, :3] += [2.0, -1.0, 0.1]  # elsewhere in the room, turned 90 degrees and leaning forward 30
    turn = np.empty(4)
    mujoco.mju_mulQuat(turn, np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]),
                       np.array([np.cos(np.pi / 12), 0, np.sin(np.pi / 12), 0]))  # fmt: skip
    for q in moved:
        mujoco.mju_mulQuat(q[3:7], turn, q[3:7].copy())
    a, b = (
        arms_onto_fixed_trunk(_humanoid_motion(still), bimanual),
        arms_onto_fixed_trunk(_humanoid_motion(moved), bimanual),
    )
    assert a.names == list(ARM_SITES)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)
    np.testing.assert_allclose(a.rotations, b.rotations, atol=1e-9)
    # At rest the shoulders land on the arm model's own; the hand goes forward or back as the
    # person's does, in the arm model's heading.
    data = mujoco.MjData(bimanual.model)
    mujoco.mj_kinematics(bimanual.model, data)
    names = [n for n, _ in bimanual.info.mimic_sites]
    shoulders = [data.site_xpos[bimanual.mimic_site_ids[names.index(f"mimic_shoulder_{s}")]] for s in "rl"]
    middle = (a.positions[0, 0] + a.positions[0, 3]) / 2
    np.testing.assert_allclose(middle, (shoulders[0] + shoulders[1]) / 2, atol=0.02)
    source = _humanoid_motion(still).site_pos[:, [n for n, _ in humanoid.info.mimic_sites].index("mimic_hand_r")]
    hand = a.positions[:, ARM_SITES.index("mimic_hand_r")]
    ahead = (source[-1] - source[0]) @ np.asarray(humanoid.info.forward_axis)
    moved_ahead = (hand[-1] - hand[0]) @ np.asarray(bimanual.info.forward_axis)
    assert abs(ahead) > 0.3 and moved_ahead == pytest.approx(ahead, rel=0.15)


def test_the_bundled_arm_library_is_clean_and_tracks_the_sites():
    library = bundled_motion_path("bimanual").parent
    manifest = json.loads((library / "library.json").read_text())
    assert {c["clip"] for c in manifest["clips"] if c["split"] == "train"} == {"111_11", "111_18"}
    for clip in ("111_11", "111_18"):
        quality = Motion.load(library / f"{clip}.npz").metadata["quality"]
        assert quality["joint_limit_violation_rate"] == 0.0 and quality["site_rmse_m"] < 0.03, (clip, quality)
        assert quality["max_self_penetration_m"] < 0.02 and quality["max_joint_velocity_rad_s"] < 30, (clip, quality)
    # The seated get-up's targets hold the right arm 6 cm inside the thorax: kept out, it ends
    # 5 cm from them, and the clip is flagged rather than trained on.
    seated = Motion.load(library / "111_10.npz").metadata["quality"]
    assert seated["max_self_penetration_m"] < 0.02 and seated["reasons"] == ["site_rmse_m 0.05079 > 0.05"]
    assert load_motion("walk", "bimanual").metadata["name"] == "111_18"  # the body's bundled motion: the pick up


def test_what_cannot_be_transferred_is_named():
    humanoid_walk = load_motion(str(bundled_motion_path("humanoid")), "humanoid")
    with pytest.raises(MotionFormatError, match="body 'legs22' has no mimic_shoulder_r"):
        arms_onto_fixed_trunk(humanoid_walk, load_body("legs22"))
    with pytest.raises(MotionFormatError, match="'bimanual' has a fixed trunk already"):
        arms_onto_fixed_trunk(load_motion("walk", "bimanual"), load_body("bimanual"))
