"""Calibration against a lab's marker placement (issue 16 item 3): a static trial, a levelled
pelvis, a standing calibration frame, and the pelvis-tilt / hip-flexion plausibility report."""

import mujoco
import numpy as np
import pytest

from biomimic.bodies import load_body
from biomimic.motion.dataset import ClipConverter, DatasetConfig, SourceOptions
from biomimic.motion.kinematics import site_poses
from biomimic.motion.library import load_motion
from biomimic.motion.markers import REST_ROTATION, MarkerSet
from biomimic.motion.motion import Motion
from biomimic.motion.quality import QualityThresholds, foot_heights, hip_flexion, pelvis_tilt
from biomimic.motion.retarget import RetargetConfig, Retargeter, joint_centre_sites, standing_frame
from biomimic.motion.synthetic import site_markers, write_c3d


def _segment_frames(body, qpos: np.ndarray, bodies: np.ndarray) -> np.ndarray:
    """(T, B, 3, 3) world frames of `bodies` at each pose."""
    data = mujoco.MjData(body.model)
    out = np.empty((len(qpos), len(bodies), 3, 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(body.model, data)
        out[t] = data.xmat[bodies].reshape(-1, 3, 3)
    return out


def _lab_markers(body, qpos: np.ndarray, fps: float) -> MarkerSet:
    """Markers as a lab places them, fixed in their segments off the body's joint-centre sites: a
    sacrum marker behind and well above the pelvis site, hip markers ahead of the joint centres
    on the pelvis (as ASIS markers are), knee and ankle markers on the outside of the joints, on
    the thigh and shank (the femoral epicondyle, the malleolus): each on the segment above its
    joint."""
    fwd = np.asarray(body.info.forward_axis)
    up = np.array([0.0, 0.0, 1.0])
    out = np.cross(fwd, up)  # to the right
    offsets = {
        "mimic_pelvis": -0.06 * fwd + 0.10 * up,
        "mimic_hip_r": 0.06 * fwd, "mimic_hip_l": 0.06 * fwd,
        "mimic_knee_r": 0.05 * out, "mimic_knee_l": -0.05 * out,
        "mimic_ankle_r": 0.04 * out, "mimic_ankle_l": -0.04 * out,
    }  # fmt: skip
    names = [n for n, _ in body.info.mimic_sites]
    ids = np.array(body.mimic_site_ids)
    pos, _ = site_poses(body.model, qpos, ids)
    own = body.model.site_bodyid[ids]
    carrier = np.where([n == "mimic_pelvis" for n in names], own, body.model.body_parentid[own])
    mat = _segment_frames(body, qpos, carrier)
    mat0 = _segment_frames(body, body.model.qpos0[None], carrier)
    for k, name in enumerate(names):
        if name in offsets:
            pos[:, k] += mat[:, k] @ (mat0[0, k].T @ offsets[name])
    return MarkerSet(fps, names, pos, None, "lab markers")


def _standing_qpos(body, frames: int) -> np.ndarray:
    q = np.tile(body.model.qpos0, (frames, 1))
    q[:, 2] -= foot_heights(body.model, q[:1]).min()
    return q


def _bias(body, source: np.ndarray, out: np.ndarray) -> tuple[float, np.ndarray]:
    fwd = body.info.forward_axis
    n = min(len(source), len(out))
    tilt = pelvis_tilt(body.model, out[:n], fwd) - pelvis_tilt(body.model, source[:n], fwd)
    hips = hip_flexion(body.model, out[:n], fwd) - hip_flexion(body.model, source[:n], fwd)
    return float(tilt.mean()), hips.mean(axis=0)


@pytest.fixture(scope="module")
def legs22_walk():
    body = load_body("legs22")
    walk = load_motion("walk", "legs22").resample(body.control_hz, body.model)
    return body, walk.qpos[:150]


def test_a_static_trial_calibrates_away_the_marker_placement(legs22_walk, tmp_path):
    """Fitted on a dynamic frame after a position-only solve, these markers bias a hip by more
    than 5 degrees for the whole clip; a static trial (through `--source.static-trial`) leaves
    about 1 degree on the pelvis and both hips, inside the joint limits, under 3 cm of site error."""
    body, qpos = legs22_walk
    fps = body.control_hz
    walk = _lab_markers(body, qpos, fps)
    old = Retargeter(body, RetargetConfig(calibration_frame=0, level_pelvis=False)).retarget(walk)
    assert np.abs(_bias(body, qpos, old.qpos)[1]).max() > 5.0

    clip = write_c3d(walk, tmp_path / "walk.c3d")
    static = write_c3d(_lab_markers(body, _standing_qpos(body, 30), fps), tmp_path / "static.c3d")
    cfg = DatasetConfig(body="legs22", source=SourceOptions(static_trial=str(static)))
    [(name, motion)] = ClipConverter(cfg).convert(clip, "walk")
    tilt, hips = _bias(body, qpos, motion.qpos)
    q = motion.metadata["quality"]
    assert abs(tilt) < 1.5 and np.abs(hips).max() < 1.5
    assert motion.metadata["calibration"]["frame"] == "static trial"
    assert q["joint_limit_violation_rate"] == 0.0 and q["site_rmse_m"] < 0.03
    assert abs(q["pelvis_tilt_deg"]) < 10 and q["hip_flexion_deg"][0] < 0 < q["hip_flexion_deg"][1]


def test_without_a_static_trial_the_pelvis_is_levelled_at_a_standing_frame(legs22_walk):
    body, qpos = legs22_walk
    out = Retargeter(body).retarget(_lab_markers(body, qpos, body.control_hz))
    tilt, hips = _bias(body, qpos, out.qpos)
    assert out.metadata["calibration"]["level_pelvis"] is True
    assert abs(tilt) < 5.0 and np.abs(hips).max() < 5.0


def test_the_full_body_with_lab_markers_keeps_its_pelvis_and_hips():
    """The same lab-style markers on MyoFullBody's legs (its trunk, head and arms at their sites):
    the levelled standing-frame calibration keeps pelvis and hips within 5 degrees, 0 % limit
    violations, site RMSE under 4 cm."""
    body = load_body("myofullbody")
    qpos = load_motion("walk", "myofullbody").resample(body.control_hz, body.model).qpos[:60]
    out = Retargeter(body).retarget(_lab_markers(body, qpos, body.control_hz))
    tilt, hips = _bias(body, qpos, out.qpos)
    q = out.metadata["quality"]
    assert abs(tilt) < 5.0 and np.abs(hips).max() < 5.0
    assert q["joint_limit_violation_rate"] == 0.0 and q["site_rmse_m"] < 0.04


def test_the_calibration_frame_is_the_most_standing_one():
    """A clip that rises from a deep crouch is calibrated on its standing end, not on frame 0."""
    body = load_body("legs22")
    qpos = _standing_qpos(body, 40)
    for side in ("r", "l"):
        for joint, sign in ((f"hip_flexion_{side}", 1.0), (f"knee_angle_{side}", -1.0)):
            qpos[:, body.model.joint(joint).qposadr[0]] = sign * np.linspace(1.4, 0.0, 40)
    markers = site_markers(body, Motion.from_poses(body, qpos, 30.0, {}), with_rotations=False)
    assert standing_frame(markers) >= 35
    markers.positions[-1, 0] = np.nan  # an unseen site: not a calibration frame
    assert standing_frame(markers) == 38


def test_a_hunched_walk_is_flagged():
    """A walk with the pelvis pitched 57 degrees forward used to pass unflagged at a low site error."""
    body = load_body("legs22")
    qpos = load_motion("walk", "legs22").resample(body.control_hz, body.model).qpos[:90].copy()
    lateral = np.cross([0.0, 0.0, 1.0], body.info.forward_axis)  # in the pelvis frame (qpos0: upright)
    pitch = np.array([np.cos(np.radians(57) / 2), *(np.sin(np.radians(57) / 2) * lateral)])
    for t in range(len(qpos)):
        mujoco.mju_mulQuat(qpos[t, 3:7], qpos[t, 3:7].copy(), pitch)
    assert np.median(pelvis_tilt(body.model, qpos, body.info.forward_axis)) == pytest.approx(57, abs=3)
    out = Retargeter(body, RetargetConfig(fix_skate=False)).retarget(_lab_markers(body, qpos, body.control_hz))
    q = out.metadata["quality"]
    assert q["pelvis_tilt_deg"] > QualityThresholds().max_pelvis_tilt_deg and q["flagged"]
    assert any(r.startswith("pelvis_tilt_deg") and "static-trial" in r for r in q["reasons"])


def _tilted_stance(body, degrees: float, frames: int) -> np.ndarray:
    """The humanoid standing with its pelvis pitched forward by `degrees` about its lateral axis,
    hips and lower spine turned back as much, so legs and trunk stand as before: only the pelvis
    differs, and no hip site moves."""
    q = np.tile(body.model.qpos0, (frames, 1))
    half = np.radians(degrees) / 2
    q[:, 3:7] = [np.cos(half), 0.0, np.sin(half), 0.0]  # about +y, the lateral axis (x forward)
    for joint in ("l_hip_y", "r_hip_y", "spine1_y"):
        q[:, body.model.joint(joint).qposadr[0]] = -np.radians(degrees)
    return q


def test_a_source_with_a_rest_pose_sets_the_pelvis_tilt_positions_cannot():
    """Site positions hardly see a pelvis pitched about the hip axis (the lumbar joints make up
    the rest): without orientations the calibration holds it level; a source whose orientations
    have a rest pose (BVH, SMPL: `REST_ROTATION`) has it tilted as measured, 20 degrees."""
    body = load_body("humanoid")
    q = _tilted_stance(body, 20.0, 20)
    ids = np.array(body.mimic_site_ids)
    pos, mat = site_poses(body.model, q, ids)
    _, mat0 = site_poses(body.model, body.model.qpos0[None], ids)
    names = [n for n, _ in body.info.mimic_sites]
    posed = mat @ np.swapaxes(mat0, -1, -2)  # each segment's turn from the rest pose, identity there
    fwd = body.info.forward_axis
    blind = Retargeter(body).retarget(MarkerSet(30.0, names, pos, None, "positions only"))
    assert abs(pelvis_tilt(body.model, blind.qpos, fwd).mean()) < 5.0
    bvh_like = MarkerSet(30.0, names, pos, posed, "bvh-like", {REST_ROTATION: np.eye(3).tolist()})
    seen = Retargeter(body).retarget(bvh_like)
    assert np.abs(pelvis_tilt(body.model, seen.qpos, fwd) - 20.0).max() < 3.0
    assert abs(seen.metadata["calibration"]["source_pelvis_tilt_deg"] - 20.0) < 0.5


def _sitting_down(body, frames: int) -> np.ndarray:
    """The humanoid from standing (the first quarter of the frames) to seated: hips and knees
    bent 90 degrees, the pelvis upright."""
    q = np.tile(body.model.qpos0, (frames, 1))
    bend = np.radians(90.0) * np.clip(np.linspace(-0.33, 1.0, frames), 0.0, 1.0)
    for side in ("l", "r"):
        q[:, body.model.joint(f"{side}_hip_y").qposadr[0]] = -bend
        q[:, body.model.joint(f"{side}_knee_y").qposadr[0]] = bend
    return q


def _hip_roll_deg(body, qpos: np.ndarray) -> np.ndarray:
    names = [n for n, _ in body.info.mimic_sites]
    pos, _ = site_poses(body.model, qpos, np.array(body.mimic_site_ids))
    line = pos[:, names.index("mimic_hip_l")] - pos[:, names.index("mimic_hip_r")]
    return np.degrees(np.arcsin(line[:, 2] / np.linalg.norm(line, axis=1)))


def test_hip_markers_fitted_standing_ride_on_the_pelvis_when_seated():
    """Hip markers off the joint centres by what CMU 111_10's calibration fitted (the left 5 cm
    ahead, the right 6 cm wide, both a little low: a skeleton's difference), fixed on the pelvis
    and fitted on a standing frame. Carried by the thighs, the seated thighs turn those offsets
    into height, and the seated hip line rolls about 5 degrees (111_10's: 13 at most); on the pelvis, where
    a joint centre belongs, it stays level within 2 degrees."""
    body = load_body("humanoid")
    qpos = _sitting_down(body, 40)
    names = [n for n, _ in body.info.mimic_sites]
    pos, _ = site_poses(body.model, qpos, np.array(body.mimic_site_ids))
    pelvis = _segment_frames(body, qpos, np.array([body.model.body("pelvis").id]))[:, 0]
    for name, offset in (("mimic_hip_l", [0.05, 0.03, -0.03]), ("mimic_hip_r", [0.0, -0.06, -0.02])):
        pos[:, names.index(name)] += pelvis @ np.array(offset)  # x forward, y left at qpos0
    markers = MarkerSet(30.0, names, pos, None, "pelvis-fixed hip markers")
    roll = {}
    for which in ("none", "all", "hips"):
        cfg = RetargetConfig(calibration_frame=0, joint_centres_on_parent=which, fix_ground=False, fix_skate=False)
        out = Retargeter(body, cfg).retarget(markers)
        roll[which] = np.abs(_hip_roll_deg(body, out.qpos[30:])).max()  # the seated frames
        assert out.metadata["quality"]["site_rmse_m"] < 0.01
    assert roll["none"] > 3.0 and roll["all"] < 2.0 and roll["hips"] < 2.0


def test_joint_centre_sites_name_the_segments_above_their_joints():
    body = load_body("humanoid")
    assert joint_centre_sites(body, "hips") == ["mimic_hip_l", "mimic_hip_r"]
    every = joint_centre_sites(body, "all")
    assert {"mimic_knee_l", "mimic_ankle_r", "mimic_elbow_l"} <= set(every) and "mimic_pelvis" not in every
    assert joint_centre_sites(body, "none") == []
    with pytest.raises(ValueError, match="joint_centres_on_parent"):
        joint_centre_sites(body, "thighs")
