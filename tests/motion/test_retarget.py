"""Retargeting: round trips for every body, calibration, contact fixes, quality metrics, ablation."""

import numpy as np
import pytest

from biomimic.bodies import BODIES, load_body
from biomimic.errors import MotionFormatError
from biomimic.motion.ablation import AblationConfig, run_ablation
from biomimic.motion.markers import MarkerSet
from biomimic.motion.quality import QualityThresholds, joint_limit_violation_rate, tendon_jump_rate
from biomimic.motion.retarget import RetargetConfig, Retargeter
from biomimic.motion.synthetic import random_motion, site_markers


def _site_rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


@pytest.mark.parametrize("name", list(BODIES))
def test_round_trip_of_a_body_motion(name):
    """Sites of a motion the body made itself retarget back within 1 cm, inside joint limits.
    Random joint motions of a standing body slide its feet (nothing keeps them planted), so the
    skate fix, which would rightly change that, is off here; the walk test below keeps it on."""
    body = load_body(name)
    seconds = 0.5 if name == "myofullbody" else 1.0
    fps = body.control_hz  # 100 Hz muscles, 30 Hz PD
    motion = random_motion(body, seconds=seconds, fps=fps, seed=3)
    out = Retargeter(body, RetargetConfig(fix_skate=False)).retarget(site_markers(body, motion))
    q = out.metadata["quality"]
    assert out.num_frames == motion.num_frames and out.fps == pytest.approx(fps)
    assert _site_rmse(out.site_pos, motion.site_pos) < 0.01  # against the original sites
    assert q["site_rmse_m"] < 0.01
    assert q["joint_limit_violation_rate"] == 0.0
    assert out.metadata["calibration"]["scale"] == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("name", ["legs22", "myolegs"])
def test_round_trip_of_the_bundled_walk_from_positions_only(name, tmp_path):
    """The shipped walk, as C3D markers (positions only, mm): every site within 1 cm."""
    from biomimic.motion.c3d import load_c3d
    from biomimic.motion.library import load_motion
    from biomimic.motion.synthetic import write_c3d

    body = load_body(name)
    walk = load_motion("walk", name)
    walk = walk.resample(100.0, body.model)
    short = type(walk)(100.0, walk.qpos[:120], walk.qvel[:120], walk.joint_names, walk.body)
    markers = load_c3d(write_c3d(site_markers(body, short, with_rotations=False), tmp_path / "walk.c3d"))
    out = Retargeter(body).retarget(markers)
    q = out.metadata["quality"]
    truth = site_markers(body, short).positions
    assert _site_rmse(out.site_pos, truth) < 0.01
    assert q["joint_limit_violation_rate"] == 0.0
    assert q["max_penetration_m"] < 0.005 and q["foot_skate_m_s"] < 0.1


def test_the_humanoids_feet_are_put_on_the_floor_and_pinned():
    """The humanoid's feet (`r_ankle`, `r_toe`, ...) are feet to the ground and skate fixes: the
    bundled CMU walk, retargeted before they were, has its feet up to 2 cm into the floor; from
    its own sites again, no foot is below the floor, and the quality report measures skating."""
    from biomimic.motion.library import load_motion
    from biomimic.motion.quality import foot_heights, has_feet

    body = load_body("humanoid")
    assert has_feet(body)
    walk = load_motion("walk", "humanoid")  # CMU 02_02
    assert foot_heights(body.model, walk.qpos).min() < -0.01
    out = Retargeter(body).retarget(site_markers(body, walk, with_rotations=False))
    q = out.metadata["quality"]
    assert foot_heights(body.model, out.qpos).min() > -0.002
    assert q["max_penetration_m"] < 0.002 and q["ground_shift_m"] > 0.01
    assert q["foot_skate_samples"] > 0 and q["foot_skate_m_s"] < 0.05


def test_calibration_recovers_a_subject_scale():
    body = load_body("legs22")
    motion = random_motion(body, seconds=0.5, seed=1)
    m = site_markers(body, motion, with_rotations=False)
    small = MarkerSet(m.fps, m.names, 0.9 * m.positions, None, "small subject")
    out = Retargeter(body).retarget(small)
    assert out.metadata["calibration"]["scale"] == pytest.approx(1 / 0.9, rel=0.02)
    assert out.metadata["quality"]["site_rmse_m"] < 0.01


def test_ground_fix_lifts_a_sunken_clip_onto_the_floor():
    body = load_body("legs22")
    motion = random_motion(body, seconds=0.5, seed=2)
    m = site_markers(body, motion, with_rotations=False)
    sunk = MarkerSet(m.fps, m.names, m.positions - [0.0, 0.0, 0.05], None, "sunk 5 cm")
    plain = Retargeter(body, RetargetConfig(fix_ground=False)).retarget(sunk).metadata["quality"]
    fixed = Retargeter(body).retarget(sunk).metadata["quality"]
    assert plain["max_penetration_m"] > 0.04
    assert fixed["max_penetration_m"] < 0.002 and fixed["max_floating_m"] < 0.01


def test_the_ground_fixs_shift_is_reported_apart_from_the_site_error(walk):
    """Issue 16 item 5: a walk captured 5 cm too high is moved down onto the floor; that constant
    offset is the ground shift (about 5 cm), not site error (which stays under 1 cm)."""
    body = load_body("legs22")
    m = site_markers(body, walk.resample(100.0, body.model), with_rotations=False)
    high = MarkerSet(m.fps, m.names, m.positions[:200] + [0.0, 0.0, 0.05], None, "5 cm up")
    quality = Retargeter(body).retarget(high).metadata["quality"]
    assert quality["site_rmse_m"] < 0.01 and quality["ground_shift_m"] == pytest.approx(0.05, abs=0.01)
    assert not quality["flagged"]


def test_skate_fix_pins_a_sliding_stance_foot():
    """Markers that wander 1 cm about (as soft-tissue artefacts do) make a planted foot slide;
    pinning the sole points in contact removes most of it."""
    from biomimic.motion.library import load_motion

    body = load_body("legs22")
    walk = load_motion("walk", "legs22").resample(100.0, body.model)
    short = type(walk)(100.0, walk.qpos[:150], walk.qvel[:150], walk.joint_names, walk.body)
    m = site_markers(body, short, with_rotations=False)
    t = np.arange(m.num_frames)[:, None] / 100.0
    phase = np.random.default_rng(0).uniform(0, 2 * np.pi, size=(2, len(m.names)))
    drift = np.zeros_like(m.positions)
    drift[..., 0] = 0.01 * np.sin(2 * np.pi * t + phase[0])
    drift[..., 1] = 0.01 * np.sin(2 * np.pi * t + phase[1])
    noisy = MarkerSet(m.fps, m.names, m.positions + drift, None, "wandering markers")
    raw = Retargeter(body, RetargetConfig(fix_skate=False)).retarget(noisy).metadata["quality"]
    pinned = Retargeter(body).retarget(noisy).metadata["quality"]
    assert raw["foot_skate_m_s"] > 0.03  # 1 cm at 1 Hz: up to 6 cm/s a side; the clean clip 1.2 cm/s
    assert pinned["foot_skate_m_s"] < 0.3 * raw["foot_skate_m_s"]
    assert pinned["site_rmse_m"] < raw["site_rmse_m"] + 0.005


def test_quality_metrics_on_signals_with_known_answers(legs22):
    import mujoco

    model = legs22.model
    q = np.tile(model.qpos0, (10, 1))
    knee = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "knee_angle_r")]
    q[3:5, knee] = model.jnt_range[model.joint("knee_angle_r").id, 0] - 0.1  # 2 of 10 frames past the limit
    assert joint_limit_violation_rate(model, q, tolerance=0.01) == pytest.approx(0.2)
    lengths = np.ones((50, 2))
    lengths[:, 1] += 0.001 * np.arange(50)  # smooth change: no jumps
    lengths[30, 0] = 1.2  # one snap of 20 % and back: two jumps among 49 x 2 frame pairs
    rate = tendon_jump_rate(lengths, 100.0, QualityThresholds())
    assert rate == pytest.approx(2 / (49 * 2))


def test_bad_site_maps_are_named():
    body = load_body("legs22")
    m = site_markers(body, random_motion(body, 0.2), with_rotations=False)
    r = Retargeter(body)
    with pytest.raises(MotionFormatError, match="does not have: \\['elbow_r'\\]"):
        r.retarget(m, site_map={"elbow_r": ["mimic_knee_r"], "hip_r": ["mimic_hip_r"]})
    with pytest.raises(MotionFormatError, match="no point named 'RKNE'"):
        r.retarget(m, site_map={"knee_r": ["RKNE"], "hip_r": ["mimic_hip_r"], "pelvis": ["mimic_pelvis"]})
    with pytest.raises(MotionFormatError, match="only 2 of"):
        r.retarget(m, site_map={"knee_r": ["mimic_knee_r"], "hip_r": ["mimic_hip_r"]})


def test_ablation_shows_what_limits_and_couplings_buy(tmp_path):
    result = run_ablation(AblationConfig(body="legs22", clips=2, seconds=1.0, out=tmp_path / "a.json"))
    full, none = result["mean"]["limits+equality"], result["mean"]["neither"]
    assert full["joint_limit_violation_rate"] == 0.0
    assert none["joint_limit_violation_rate"] > 0.0
    assert (tmp_path / "a.json").is_file()


def test_a_source_read_with_the_wrong_up_axis_is_flagged_with_a_hint(tmp_path):
    """Issue 16, item 14: the shipped walk written as a y-up C3D and read as z-up lies on its side;
    the report flags it and names the likely cause. Read with the right axis, it is upright."""
    from biomimic.motion.c3d import load_c3d
    from biomimic.motion.library import load_motion
    from biomimic.motion.markers import up_rotation
    from biomimic.motion.synthetic import write_c3d

    body = load_body("legs22")
    walk = load_motion("walk", "legs22").resample(100.0, body.model)
    short = type(walk)(100.0, walk.qpos[:60], walk.qvel[:60], walk.joint_names, walk.body)
    markers = site_markers(body, short, with_rotations=False)
    y_up = MarkerSet(markers.fps, markers.names, markers.positions @ up_rotation("y"), source="y-up")  # z -> y
    path = write_c3d(y_up, tmp_path / "yup.c3d")
    wrong = Retargeter(body).retarget(load_c3d(path, up_axis="z")).metadata["quality"]
    right = Retargeter(body).retarget(load_c3d(path, up_axis="y")).metadata["quality"]
    assert wrong["upright"] < 0.3 and wrong["flagged"]
    assert any("--source.up-axis" in r for r in wrong["reasons"])
    assert right["upright"] > 0.9 and not any("upright" in r for r in right["reasons"])


def test_a_site_map_that_does_not_fit_points_at_the_option(tmp_path):
    """Issue 16, item 9: a marker set the default map does not fit names the missing point and
    the option that fixes it."""
    from biomimic.motion.retarget import map_to_sites
    from biomimic.motion.site_maps import BVH

    body = load_body("legs22")
    names = ["pelvis_center", "RHip", "RKnee", "RAnkle", "RToe"]  # a 3ds Max-like naming
    markers = MarkerSet(100.0, names, np.zeros((3, len(names), 3)), source="max.bvh")
    legs = {k: v for k, v in BVH.items() if k in ("pelvis", "hip_r", "knee_r", "ankle_r", "toe_r")}
    with pytest.raises(MotionFormatError, match=r"no point named 'Hips'.*--source.site-map FILE.json"):
        map_to_sites(markers, body, legs)
