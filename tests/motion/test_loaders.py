"""Each loader on files the tests write themselves, with known answers, and malformed files."""

import mujoco
import numpy as np
import pytest

from biomimic.bodies import load_body
from biomimic.errors import MotionFormatError
from biomimic.motion.bvh import load_bvh
from biomimic.motion.c3d import load_c3d
from biomimic.motion.joint_angles import load_angle_csv, load_opensim
from biomimic.motion.markers import MarkerSet
from biomimic.motion.smpl import MODEL_PATH_ENV, SMPLH_JOINTS, SMPLX_JOINTS, load_amass, load_smpl_model, load_smplx
from biomimic.motion.synthetic import write_c3d, write_smpl_like_model


@pytest.fixture(scope="module")
def smplh_model(tmp_path_factory):
    return write_smpl_like_model(tmp_path_factory.mktemp("smpl") / "smplh" / "male" / "model.npz", "SMPLH")


@pytest.fixture(scope="module")
def smplx_model(tmp_path_factory):
    return write_smpl_like_model(tmp_path_factory.mktemp("smplx") / "SMPLX_NEUTRAL.npz", "SMPLX")


def _amass(path, T=5, poses=None, **extra):
    data = {
        "poses": np.zeros((T, 156)) if poses is None else poses,
        "trans": np.tile([0.1, 0.2, 0.9], (T, 1)),
        "betas": np.zeros(16),
        "gender": np.array("male"),
        "mocap_framerate": np.array(120.0),
    }
    data.update(extra)
    np.savez(path, **data)
    return path


def _vec(name):
    return SMPLH_JOINTS.index(name)


def test_amass_rest_pose_puts_joints_at_the_regressed_rest_plus_translation(tmp_path, smplh_model):
    model = load_smpl_model(smplh_model)
    markers = load_amass(_amass(tmp_path / "clip.npz"), model_path=str(smplh_model.parents[1]))
    assert markers.names == SMPLH_JOINTS and markers.fps == 120.0
    rest = model.rest_joints(np.zeros(16))
    expected = rest - rest[0] + rest[0] + np.array([0.1, 0.2, 0.9])
    np.testing.assert_allclose(markers.positions[0], expected, atol=1e-12)
    np.testing.assert_allclose(markers.rotations[0], np.broadcast_to(np.eye(3), (52, 3, 3)), atol=1e-12)


def test_amass_knee_rotation_moves_the_ankle_about_the_knee(tmp_path, smplh_model):
    poses = np.zeros((3, 156))
    poses[:, 3 * _vec("left_knee")] = np.pi / 2  # 90 deg about x
    markers = load_amass(_amass(tmp_path / "bent.npz", T=3, poses=poses), model_path=str(smplh_model))
    rest = load_smpl_model(smplh_model).rest_joints(np.zeros(16))
    knee, ankle = _vec("left_knee"), _vec("left_ankle")
    d = rest[ankle] - rest[knee]
    Rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    np.testing.assert_allclose(markers.positions[0, ankle] - markers.positions[0, knee], Rx @ d, atol=1e-12)
    # The other leg is untouched.
    r = _vec("right_ankle")
    np.testing.assert_allclose(markers.positions[0, r], rest[r] + [0.1, 0.2, 0.9], atol=1e-12)


def test_betas_change_segment_lengths(tmp_path, smplh_model):
    betas = np.zeros(16)
    betas[0] = 1.0  # the generated model's first shape direction stretches height by 5 %
    a = load_amass(_amass(tmp_path / "a.npz"), model_path=str(smplh_model))
    b = load_amass(_amass(tmp_path / "b.npz", betas=betas), model_path=str(smplh_model))
    knee, ankle = _vec("left_knee"), _vec("left_ankle")
    la = np.linalg.norm(a.positions[0, ankle] - a.positions[0, knee])
    lb = np.linalg.norm(b.positions[0, ankle] - b.positions[0, knee])
    assert lb > la * 1.02


def test_y_up_source_is_turned_z_up(tmp_path, smplh_model):
    z = load_amass(_amass(tmp_path / "z.npz"), model_path=str(smplh_model), up_axis="z")
    y = load_amass(_amass(tmp_path / "y.npz"), model_path=str(smplh_model), up_axis="y")
    head, pelvis = _vec("head"), _vec("pelvis")
    # In the model's own frame the head is above the pelvis along +y; turned z-up it is along +z.
    assert (z.positions[0, head] - z.positions[0, pelvis])[1] > 0.5
    assert (y.positions[0, head] - y.positions[0, pelvis])[2] > 0.5


def test_smpl_files_without_a_model_name_the_setting(tmp_path, monkeypatch):
    monkeypatch.delenv(MODEL_PATH_ENV, raising=False)
    with pytest.raises(MotionFormatError, match=MODEL_PATH_ENV) as err:
        load_amass(_amass(tmp_path / "clip.npz"))
    assert str(err.value).startswith(f"{tmp_path / 'clip.npz'}: ") and "--source.smpl-model" in str(err.value)
    with pytest.raises(MotionFormatError, match="gender 'male'") as err:
        load_amass(_amass(tmp_path / "clip.npz"), model_path=str(tmp_path))
    assert str(err.value).startswith(f"{tmp_path / 'clip.npz'}: ")


def test_malformed_amass_files_name_the_field(tmp_path, smplh_model):
    bad = np.zeros((4, 156))
    bad[2, 7] = np.nan
    with pytest.raises(MotionFormatError, match="'poses' has NaN.*frame 2"):
        load_amass(_amass(tmp_path / "nan.npz", T=4, poses=bad), model_path=str(smplh_model))
    with pytest.raises(MotionFormatError, match="'trans' has 3"):
        _amass(tmp_path / "short.npz", T=4)
        data = dict(np.load(tmp_path / "short.npz"))
        data["trans"] = data["trans"][:3]
        np.savez(tmp_path / "short.npz", **data)
        load_amass(tmp_path / "short.npz", model_path=str(smplh_model))
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionFormatError, match="not a readable"):
        load_amass(tmp_path / "junk.npz", model_path=str(smplh_model))


def test_smplx_parameters(tmp_path, smplx_model):
    T = 4
    pose_body = np.zeros((T, 63))
    pose_body[:, 3 * (SMPLX_JOINTS.index("right_elbow") - 1) + 1] = 0.5  # about y
    path = tmp_path / "x.npz"
    np.savez(
        path,
        root_orient=np.zeros((T, 3)),
        pose_body=pose_body,
        pose_hand=np.zeros((T, 90)),
        trans=np.zeros((T, 3)),
        betas=np.zeros(10),
        mocap_frame_rate=np.array(30.0),
    )
    markers = load_smplx(path, model_path=str(smplx_model))
    assert markers.names == SMPLX_JOINTS and markers.num_frames == T and markers.fps == 30.0
    e, w = SMPLX_JOINTS.index("right_elbow"), SMPLX_JOINTS.index("right_wrist")
    rest = load_smpl_model(smplx_model).rest_joints(np.zeros(10))
    c, s = np.cos(0.5), np.sin(0.5)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    np.testing.assert_allclose(markers.positions[1, w] - markers.positions[1, e], Ry @ (rest[w] - rest[e]), atol=1e-12)
    np.savez(tmp_path / "bad.npz", root_orient=np.zeros((T, 3)), pose_body=np.zeros((T, 60)), trans=np.zeros((T, 3)))
    with pytest.raises(MotionFormatError, match=r"'pose_body' must have shape \(frames, 63\)"):
        load_smplx(tmp_path / "bad.npz", model_path=str(smplx_model))


BVH = """HIERARCHY
ROOT Hips
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition {order}
  JOINT Thigh
  {{
    OFFSET 0 -40 0
    CHANNELS 3 {order}
    End Site
    {{
      OFFSET 0 -40 0
    }}
  }}
}}
MOTION
Frames: 2
Frame Time: 0.02
{frames}
"""


def _bvh(path, order="Zrotation Xrotation Yrotation", frames=None):
    frames = frames or ["0 90 0 0 0 0 0 0 0", "10 90 0 90 0 0 30 0 0"]
    path.write_text(BVH.format(order=order, frames="\n".join(frames)))
    return path


def test_bvh_positions_units_and_up_axis(tmp_path):
    m = load_bvh(_bvh(tmp_path / "a.bvh"), unit="cm", up_axis="y")
    assert m.names == ["Hips", "Thigh", "Thigh_end"] and m.fps == pytest.approx(50.0)
    # Frame 0: hips 90 cm up (y up -> z up), thigh 40 cm below, its end 40 cm further.
    np.testing.assert_allclose(m.positions[0], [[0, 0, 0.9], [0, 0, 0.5], [0, 0, 0.1]], atol=1e-12)
    # Frame 1: hips turned 90 deg about the source z axis (first channel), then the thigh 30 deg
    # about its own z; the down-pointing leg swings in the x-y plane of the source.
    leg = m.positions[1, 2] - m.positions[1, 1]
    angle = np.deg2rad(120.0)
    src = np.array([0.4 * np.sin(angle), -0.4 * np.cos(angle), 0.0])  # Rz(120) @ (0, -0.4, 0)
    np.testing.assert_allclose(leg, [src[0], -src[2], src[1]], atol=1e-12)


def test_bvh_channel_order_is_honoured(tmp_path):
    frames = ["0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 90 90 0"]
    zxy = load_bvh(_bvh(tmp_path / "zxy.bvh", "Zrotation Xrotation Yrotation", frames), unit="m", up_axis="z")
    xzy = load_bvh(_bvh(tmp_path / "xzy.bvh", "Xrotation Zrotation Yrotation", frames), unit="m", up_axis="z")
    Rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    down = np.array([0, -40, 0])
    # ZXY: the first channel (value 90) is the z rotation, the second the x rotation.
    np.testing.assert_allclose(zxy.positions[1, 2] - zxy.positions[1, 1], Rz @ Rx @ down, atol=1e-9)
    np.testing.assert_allclose(xzy.positions[1, 2] - xzy.positions[1, 1], Rx @ Rz @ down, atol=1e-9)


def test_a_rest_pose_frame_0_is_left_out(tmp_path):
    """The CMU BVH release puts the skeleton's reference pose in frame 0 (root rotation exactly
    zero) and jumps from it to the motion (issue 16, item 8): it is left out, with a warning and
    a note in the metadata; a clip whose frame 0 is motion keeps it."""
    motion = [f"{t} 90 0 {85 + t} 0 0 {30 + 0.5 * t} 0 0" for t in range(10)]  # turned 85 deg, knee bent
    text = BVH.format(order="Zrotation Xrotation Yrotation", frames="\n".join(["0 90 0 0 0 0 0 0 0", *motion]))
    (tmp_path / "cmu.bvh").write_text(text.replace("Frames: 2", "Frames: 11"))
    with pytest.warns(UserWarning, match="frame 0 is a rest pose"):
        m = load_bvh(tmp_path / "cmu.bvh")
    assert m.num_frames == 10 and m.metadata["dropped_rest_pose_frame"] is True
    smooth = BVH.format(order="Zrotation Xrotation Yrotation", frames="\n".join(motion)).replace(
        "Frames: 2", "Frames: 10"
    )
    (tmp_path / "motion.bvh").write_text(smooth)
    kept = load_bvh(tmp_path / "motion.bvh")
    assert kept.num_frames == 10 and kept.metadata["dropped_rest_pose_frame"] is False


def test_malformed_bvh_files(tmp_path):
    with pytest.raises(MotionFormatError, match="unknown channel 'Wrotation'"):
        load_bvh(_bvh(tmp_path / "c.bvh", order="Zrotation Wrotation Yrotation"))
    with pytest.raises(MotionFormatError, match=r"header says 2 frames of 9 channels, the data holds 1\.89"):
        load_bvh(_bvh(tmp_path / "n.bvh", frames=["0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 0"]))
    with pytest.raises(MotionFormatError, match="frame 1, channel 4: 'abc' is not a number"):
        load_bvh(_bvh(tmp_path / "v.bvh", frames=["0 0 0 0 0 0 0 0 0", "0 0 0 0 abc 0 0 0 0"]))
    (tmp_path / "h.bvh").write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n")
    with pytest.raises(MotionFormatError, match="expected a number for OFFSET of Hips"):
        load_bvh(tmp_path / "h.bvh")


def test_c3d_round_trip_units_and_gaps(tmp_path):
    rng = np.random.default_rng(0)
    pos = rng.uniform(-1, 1, size=(6, 3, 3))
    pos[2:4, 1] = np.nan  # marker B lost for two frames
    written = MarkerSet(200.0, ["A", "B", "C"], pos)
    m = load_c3d(write_c3d(written, tmp_path / "trial.c3d", unit="mm"))
    assert m.names == ["A", "B", "C"] and m.fps == 200.0 and m.metadata["file_unit"] == "mm"
    np.testing.assert_allclose(m.positions[:, 0], pos[:, 0], atol=1e-5)  # stored as float32 mm
    assert np.isnan(m.positions[2:4, 1]).all()
    filled = m.combine({"knee": ["B"], "mid": ["A", "C"]})
    np.testing.assert_allclose(filled.positions[2, 0], pos[1, 1] + (pos[4, 1] - pos[1, 1]) / 3, atol=1e-5)
    np.testing.assert_allclose(filled.positions[:, 1], 0.5 * (pos[:, 0] + pos[:, 2]), atol=1e-5)
    with pytest.raises(MotionFormatError, match="no point named 'RKNE'"):
        m.combine({"knee_r": ["RKNE"]})
    (tmp_path / "bad.c3d").write_bytes(b"\x00" * 100)
    with pytest.raises(MotionFormatError, match="not a readable C3D"):
        load_c3d(tmp_path / "bad.c3d")


MOT = """Coordinates
version=1
nRows=3
nColumns=6
inDegrees={deg}
endheader
time\tpelvis_tx\tpelvis_ty\tpelvis_tz\thip_flexion_r\tknee_angle_r\tlumbar_extension
0.00\t0.0\t0.95\t0.0\t{a}\t{k}\t5
0.01\t0.01\t0.95\t0.0\t{a}\t{k}\t5
0.02\t0.02\t0.95\t0.0\t{a}\t{k}\t5
"""


def test_opensim_mot_degrees_signs_and_root(tmp_path, legs22):
    import mujoco

    path = tmp_path / "ik.mot"
    path.write_text(MOT.format(deg="yes", a="30", k="45"))
    with pytest.warns(UserWarning, match="lumbar_extension"):
        motion = load_opensim(path, legs22)
    model = legs22.model
    adr = lambda j: model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]  # noqa: E731
    assert motion.fps == pytest.approx(100.0)
    np.testing.assert_allclose(motion.qpos[:, adr("hip_flexion_r")], np.deg2rad(30))
    np.testing.assert_allclose(motion.qpos[:, adr("knee_angle_r")], -np.deg2rad(45))  # legs22: knee flexion negative
    # OpenSim x forward, y up -> the body's forward axis (-y) and z up.
    np.testing.assert_allclose(motion.qpos[2, :3], [0.0, -0.02, 0.95], atol=1e-12)
    assert motion.metadata["dropped_columns"] == ["lumbar_extension"]
    path.write_text(MOT.format(deg="no", a="0.5", k="0.7"))
    with pytest.warns(UserWarning):
        np.testing.assert_allclose(load_opensim(path, legs22).qpos[0, adr("hip_flexion_r")], 0.5)
    with pytest.raises(MotionFormatError, match="lumbar_extension"):
        load_opensim(path, legs22, strict=True)


def test_malformed_opensim_and_csv(tmp_path, legs22):
    p = tmp_path / "x.mot"
    p.write_text(MOT.format(deg="yes", a="30", k="45").replace("inDegrees=yes\n", ""))
    with pytest.raises(MotionFormatError, match="inDegrees"):
        load_opensim(p, legs22)
    p.write_text(MOT.format(deg="yes", a="30", k="4x5"))
    with pytest.raises(MotionFormatError, match="line 8, column 'knee_angle_r': '4x5' is not a number"):
        load_opensim(p, legs22)
    c = tmp_path / "a.csv"
    c.write_text("time,hip_flexion_r,knee_angel_r\n0,10,20\n0.01,11,21\n")
    with pytest.raises(MotionFormatError, match="knee_angel_r"):
        load_angle_csv(c, legs22)
    c.write_text("time,hip_flexion_r\n0,10\n0.01\n")
    with pytest.raises(MotionFormatError, match="line 3 has 1 values"):
        load_angle_csv(c, legs22)


def test_csv_joint_angles_in_radians_without_time(tmp_path, legs22):
    import mujoco

    c = tmp_path / "b.csv"
    c.write_text("hip_flexion_l,ankle_angle_l\n0.1,0.2\n0.2,0.1\n0.3,0.0\n")
    with pytest.raises(MotionFormatError, match="--source.fps"):
        load_angle_csv(c, legs22, angle_unit="rad")
    m = load_angle_csv(c, legs22, angle_unit="rad", fps=50)
    j = mujoco.mj_name2id(legs22.model, mujoco.mjtObj.mjOBJ_JOINT, "hip_flexion_l")
    np.testing.assert_allclose(m.qpos[:, legs22.model.jnt_qposadr[j]], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(m.qvel[1, legs22.model.jnt_dofadr[j]], 5.0)  # 0.1 rad per 1/50 s


def test_two_person_smplx(tmp_path, smplx_model):
    from biomimic.motion.smpl import smplx_people

    T = 3
    trans = np.stack([np.zeros((T, 3)), np.tile([1.0, 0.0, 0.0], (T, 1))])  # the second person 1 m away
    path = tmp_path / "pair.npz"
    np.savez(
        path,
        root_orient=np.zeros((2, T, 3)),
        pose_body=np.zeros((2, T, 63)),
        trans=trans,
        betas=np.zeros((2, 10)),
        fps=np.array(30.0),
    )
    assert smplx_people(path) == 2
    with pytest.raises(MotionFormatError, match="holds 2 people; choose one with person=0..1"):
        load_smplx(path, model_path=str(smplx_model))
    a = load_smplx(path, model_path=str(smplx_model), person=0)
    b = load_smplx(path, model_path=str(smplx_model), person=1)
    np.testing.assert_allclose(b.positions - a.positions, np.broadcast_to([1.0, 0, 0], a.positions.shape), atol=1e-12)
    assert b.metadata["person"] == 1


def test_opensim_sto_states_file(tmp_path, legs22):
    import mujoco

    sto = tmp_path / "states.sto"
    sto.write_text(
        "version=1\nnRows=3\nnColumns=3\ninDegrees=no\nendheader\n"
        "time\tankle_angle_l\thip_adduction_l\n0.0\t0.1\t0.05\n0.005\t0.12\t0.05\n0.01\t0.14\t0.05\n"
    )
    m = load_opensim(sto, legs22)
    model = legs22.model
    ankle = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "ankle_angle_l")]
    add = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "hip_adduction_l")]
    assert m.fps == pytest.approx(200.0)
    np.testing.assert_allclose(m.qpos[:, ankle], [0.1, 0.12, 0.14])
    np.testing.assert_allclose(m.qpos[:, add], -0.05)  # legs22's left adduction axis points the other way
    sto.write_text("version=1\ninDegrees=no\ntime\tankle_angle_l\n0\t0.1\n")
    with pytest.raises(MotionFormatError, match="no 'endheader' line"):
        load_opensim(sto, legs22)


class _Payload:
    """Unpickling this runs a shell command: what a crafted model file would carry."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


def test_a_pkl_model_runs_no_code_unless_trusted(tmp_path, smplh_model):
    import pickle

    from biomimic.motion.dataset import DatasetConfig, SourceOptions, retarget_dataset

    marker = tmp_path / "code-ran"
    models = tmp_path / "models"
    models.mkdir()
    with (models / "SMPLH_MALE.pkl").open("wb") as f:
        pickle.dump({"v_template": _Payload(marker)}, f)
    with pytest.raises(MotionFormatError, match="--source.trust-pickle"):
        load_smpl_model(models / "SMPLH_MALE.pkl")
    clip = _amass(tmp_path / "clip.npz")
    with pytest.raises(MotionFormatError, match="can run code"):  # found by the folder lookup itself
        load_amass(clip, model_path=str(models))
    cfg = DatasetConfig(workers=1, source=SourceOptions(smpl_model=str(models)))
    rows = retarget_dataset(clip, tmp_path / "out", cfg, progress=False)
    assert rows[0]["status"] == "error" and "can run code" in rows[0]["error"]
    assert not marker.exists()
    # With the opt-in a real pickled model loads, with a warning.
    with np.load(smplh_model) as f:
        arrays = {k: f[k] for k in f.files}
    with (models / "SMPLH_MALE.pkl").open("wb") as f:
        pickle.dump(arrays, f)
    with pytest.warns(UserWarning, match="unpickling"):
        model = load_smpl_model(models / "SMPLH_MALE.pkl", trust_pickle=True)
    assert model.num_joints == len(SMPLH_JOINTS)


def test_opensim4_state_labels_name_the_coordinates(tmp_path, legs22):
    """OpenSim 4 writes `/jointset/<joint>/<coordinate>/value` and `/speed` columns."""
    import mujoco

    sto = tmp_path / "states.sto"
    sto.write_text(
        "version=1\ninDegrees=no\nendheader\n"
        "time\t/jointset/knee_r/knee_angle_r/value\t/jointset/knee_r/knee_angle_r/speed\n"
        "0.0\t0.3\t0.5\n0.01\t0.31\t0.5\n0.02\t0.32\t0.5\n"
    )
    m = load_opensim(sto, legs22, strict=True)  # strict: every column maps onto the body
    knee = legs22.model.jnt_qposadr[mujoco.mj_name2id(legs22.model, mujoco.mjtObj.mjOBJ_JOINT, "knee_angle_r")]
    np.testing.assert_allclose(m.qpos[:, knee], [-0.3, -0.31, -0.32])  # legs22's knee flexes negative
    assert m.metadata["mapped_columns"] == ["knee_angle_r"]


def test_a_gait2392_knee_sign_is_detected_and_flipped(tmp_path, legs22):
    """Issue 16, item 1: the gait2392 family stores knee flexion negative. The bundled walk's
    knee angles written that way land as the walk's own (no hyperextension), with a warning and
    the convention in the metadata; stated explicitly, the sign is taken as stated."""
    import mujoco

    from biomimic.motion.library import load_motion
    from biomimic.motion.quality import joint_limit_violation_rate

    walk = load_motion("walk", "legs22")
    adr = {
        j: legs22.model.jnt_qposadr[mujoco.mj_name2id(legs22.model, mujoco.mjtObj.mjOBJ_JOINT, j)]
        for j in ("knee_angle_r", "knee_angle_l")
    }
    flexion = {j: -np.rad2deg(walk.qpos[:, a]) for j, a in adr.items()}  # legs22 knees flex negative: OpenSim positive
    t = np.arange(walk.num_frames) / walk.fps
    rows = "".join(
        f"{t[i]:.5f}\t{-flexion['knee_angle_r'][i]:.6f}\t{-flexion['knee_angle_l'][i]:.6f}\n" for i in range(len(t))
    )
    path = tmp_path / "gait2392_ik.mot"
    path.write_text(f"Coordinates\nversion=1\ninDegrees=yes\nendheader\ntime\tknee_angle_r\tknee_angle_l\n{rows}")
    with pytest.warns(UserWarning, match="knee flexion is negative"):
        m = load_opensim(path, legs22)
    for a in adr.values():
        np.testing.assert_allclose(m.qpos[:, a], walk.qpos[:, a], atol=1e-6)
    assert m.metadata["conventions"]["knee_flexion"].startswith("negative (detected")
    assert joint_limit_violation_rate(legs22.model, m.qpos, 1e-3) == 0.0
    stated = load_opensim(path, legs22, knee_flexion="positive")  # the user's word wins
    assert joint_limit_violation_rate(legs22.model, stated.qpos, 1e-3) > 0.5  # hyperextended, as stated


def test_a_duplicate_c3d_label_leaves_the_other_markers_usable(tmp_path):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = np.array([100.0])
    c["parameters"]["POINT"]["LABELS"]["value"] = ("LASI", "LASI", "RASI", "SACR")
    c.add_parameter("POINT", "UNITS", "mm")
    pts = np.ones((4, 4, 5))
    pts[:3] = np.arange(4 * 3 * 5, dtype=float).reshape(3, 4, 5)
    c["data"]["points"] = pts
    c.write(str(tmp_path / "dup.c3d"))
    m = load_c3d(tmp_path / "dup.c3d")
    assert m.names == ["LASI#1", "LASI#2", "RASI", "SACR"] and m.metadata["duplicate_labels"] == ["LASI"]
    assert m.combine({"pelvis": ["RASI", "SACR"]}).num_frames == 5  # a map without LASI works
    with pytest.raises(MotionFormatError, match=r"several points are labelled 'LASI' \(LASI#1, LASI#2\)"):
        m.combine({"hip": ["LASI"]})


def test_opensim_trunk_and_arms_reach_myofullbody(tmp_path):
    """Issue 16 item 7: the Rajagopal / gait2392 back and shoulder coordinates drive MyoFullBody's
    lumbar and shoulder joints (other names, another parameterization), checked on the body's own
    geometry: the torso turns 20 degrees forward in the pelvis, the right upper arm points where
    60 degrees of flexion and 20 of abduction put it, the left 30 degrees forward."""
    from biomimic.motion.joint_angles import opensim_to_world
    from biomimic.motion.kinematics import axis_rotation

    body = load_body("myofullbody")
    model = body.model
    cols = {"lumbar_extension": -20.0, "arm_flex_r": 60.0, "arm_add_r": -20.0, "arm_flex_l": 30.0,
            "wrist_flex_r": 30.0, "wrist_dev_l": 15.0}  # fmt: skip
    path = tmp_path / "rajagopal.mot"
    path.write_text(
        "Coordinates\nversion=1\ninDegrees=yes\nendheader\ntime\t" + "\t".join(cols) + "\n"
        + "".join(f"{t / 100:.2f}\t" + "\t".join(str(v) for v in cols.values()) + "\n" for t in range(5))
    )  # fmt: skip
    motion = load_opensim(path, body)
    assert motion.metadata["dropped_columns"] == [] and set(cols) <= set(motion.metadata["mapped_columns"])
    data = mujoco.MjData(model)

    def frames(qpos):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        names = [n for n, _ in body.info.mimic_sites]
        site = {n: data.site_xpos[body.mimic_site_ids[names.index(n)]].copy() for n in names}
        rot = {b: data.xmat[model.body(b).id].reshape(3, 3).copy() for b in ("sacrum", "torso", "thorax")}
        return site, rot

    rest_site, rest_rot = frames(model.qpos0)
    site, rot = frames(motion.qpos[2])
    turn = (rest_rot["sacrum"].T @ rest_rot["torso"]) @ (rot["sacrum"].T @ rot["torso"]).T
    assert np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1))) == pytest.approx(20, abs=1)
    W = opensim_to_world(body.info.forward_axis)
    deg = np.radians
    for side, osim in (
        ("r", axis_rotation(2, deg(60)) @ axis_rotation(0, deg(-20))),
        ("l", axis_rotation(2, deg(30))),
    ):
        rest = rest_site[f"mimic_elbow_{side}"] - rest_site[f"mimic_shoulder_{side}"]
        now = site[f"mimic_elbow_{side}"] - site[f"mimic_shoulder_{side}"]
        # The torso's own turn carries the arm with it: compare in the thorax's frame.
        thorax_turn = rot["thorax"] @ rest_rot["thorax"].T
        expected = W @ osim @ W.T @ rest
        cos = (thorax_turn.T @ now) @ expected / (np.linalg.norm(now) * np.linalg.norm(expected))
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 4, side
    forward = np.asarray(body.info.forward_axis)
    assert (site["mimic_elbow_r"] - site["mimic_shoulder_r"]) @ forward > 0.1
    # the wrists: by their MoBL-ARMS names (flexion_r, deviation_l), in radians
    for column, joint in (("wrist_flex_r", "flexion_r"), ("wrist_dev_l", "deviation_l")):
        assert motion.qpos[2, model.joint(joint).qposadr[0]] == pytest.approx(np.radians(cols[column]))
