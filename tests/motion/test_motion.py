from dataclasses import replace

import numpy as np
import pytest

from biomimic.errors import MotionFormatError
from biomimic.motion import Motion


def _tiny(legs22, frames=20):
    qpos = np.tile(legs22.model.qpos0, (frames, 1))
    qpos[:, 0] = np.linspace(0, 0.2, frames)
    return Motion(
        fps=100.0,
        qpos=qpos,
        qvel=np.zeros((frames, legs22.model.nv)),
        joint_names=legs22.joint_names,
        body="legs22",
        metadata={"source": "test"},
    )


def _write(path, **arrays):
    np.savez(path, **arrays)
    return path


def test_roundtrip(tmp_path, legs22):
    m = _tiny(legs22)
    loaded = Motion.load(m.save(tmp_path / "m.npz"))
    np.testing.assert_array_equal(loaded.qpos, m.qpos)
    assert loaded.joint_names == m.joint_names and loaded.metadata == {"source": "test"}
    loaded.check_body(legs22.model)


def _arrays(m):
    return {
        "schema_version": np.int64(1),
        "fps": np.float64(m.fps),
        "qpos": m.qpos,
        "qvel": m.qvel,
        "joint_names": np.array(m.joint_names),
        "body": np.array("legs22"),
        "metadata": np.array("{}"),
    }


def test_missing_array(tmp_path, legs22):
    arrays = _arrays(_tiny(legs22))
    del arrays["qvel"]
    with pytest.raises(MotionFormatError, match=r"missing array\(s\) \['qvel'\]"):
        Motion.load(_write(tmp_path / "m.npz", **arrays))


def test_shape_mismatch(tmp_path, legs22):
    arrays = _arrays(_tiny(legs22))
    arrays["qvel"] = arrays["qvel"][:-3]
    with pytest.raises(MotionFormatError, match="qpos has 20 frames but qvel has 17"):
        Motion.load(_write(tmp_path / "m.npz", **arrays))


def test_nan_names_the_frame(tmp_path, legs22):
    arrays = _arrays(_tiny(legs22))
    arrays["qpos"] = arrays["qpos"].copy()
    arrays["qpos"][7, 9] = np.nan
    with pytest.raises(MotionFormatError, match="qpos has NaN.*frame 7"):
        Motion.load(_write(tmp_path / "m.npz", **arrays))


@pytest.mark.parametrize("fps", [0.0, -5.0, np.nan, 1e6])
def test_wrong_fps(tmp_path, legs22, fps):
    arrays = _arrays(_tiny(legs22))
    arrays["fps"] = np.float64(fps)
    with pytest.raises(MotionFormatError, match="fps must be between"):
        Motion.load(_write(tmp_path / "m.npz", **arrays))


def test_unknown_joint(legs22):
    m = _tiny(legs22)
    m.joint_names = ["root", "hip_flexion_r", "wing_flap_l"] + m.joint_names[3:]
    with pytest.raises(MotionFormatError, match="wing_flap_l"):
        m.check_body(legs22.model)


def test_not_an_npz(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"this is not a zip file")
    with pytest.raises(MotionFormatError, match="not a readable .npz"):
        Motion.load(bad)
    with pytest.raises(MotionFormatError, match="no such motion file"):
        Motion.load(tmp_path / "absent.npz")


def test_truncated_file(tmp_path, legs22):
    path = _tiny(legs22).save(tmp_path / "m.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(MotionFormatError):
        Motion.load(path)


def test_failed_save_keeps_the_old_file(tmp_path, legs22, monkeypatch):
    m = _tiny(legs22)
    path = m.save(tmp_path / "m.npz")
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError, match="disk full"):
        m.save(path)
    assert path.read_bytes() == before
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_resample_keeps_period_and_unit_quaternions(walk, legs22):
    r = walk.resample(100.0, legs22.model)
    assert r.fps == 100.0
    assert abs(r.duration - walk.duration) < 0.5 / 100
    np.testing.assert_allclose(np.linalg.norm(r.qpos[:, 3:7], axis=1), 1.0, atol=1e-9)
    # Every second frame of a 200 -> 100 Hz resample is an original frame.
    np.testing.assert_allclose(r.qpos[5], walk.qpos[10], atol=1e-9)


def test_retimed_plays_the_same_path_faster_at_the_same_frame_rate(legs22):
    m = _tiny(legs22)
    m = replace(m, qvel=np.full_like(m.qvel, 0.5), metadata={"name": "rise", "seat": {"height": 0.4}})
    fast = m.retimed(2.0, legs22.model)
    assert fast.fps == m.fps and fast.num_frames == 10
    np.testing.assert_allclose(fast.qpos[:, 0], m.qpos[::2, 0], atol=1e-12)  # frame k is the original's 2k
    np.testing.assert_allclose(fast.qvel, 1.0)  # velocities double
    assert fast.metadata == {"name": "rise_x2", "seat": {"height": 0.4}, "retimed_speed": 2.0}


def test_retimed_walk_keeps_its_loop(walk, legs22):
    slow = walk.retimed(0.5, legs22.model)
    assert abs(slow.duration - 2 * walk.duration) < 1.5 / walk.fps
    assert slow.cyclic
    np.testing.assert_allclose(slow.loop_offset, walk.loop_offset)


@pytest.mark.parametrize("speed", ["0", "-1", "nan"])
def test_retime_refuses_a_speed_that_is_not_positive_and_writes_nothing(tmp_path, legs22, capsys, speed):
    from biomimic.cli import main

    src = _tiny(legs22).save(tmp_path / "m.npz")
    assert main(["retime", str(src), str(tmp_path / "out.npz"), "--speed", speed]) == 2
    assert "speed must be a positive finite number" in capsys.readouterr().err
    assert not (tmp_path / "out.npz").exists()
