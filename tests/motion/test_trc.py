"""OpenSim TRC marker files: read back in metres, z up, lost markers as gaps; malformed files
named by line and field; a TRC walk retargets through `biomimic retarget`."""

import numpy as np
import pytest

from biomimic.errors import MotionFormatError
from biomimic.motion.dataset import DatasetConfig, SourceOptions, retarget_dataset, source_window
from biomimic.motion.markers import MarkerSet
from biomimic.motion.motion import Motion
from biomimic.motion.retarget import RetargetConfig
from biomimic.motion.synthetic import site_markers, write_trc
from biomimic.motion.trc import load_trc


@pytest.fixture
def markers(legs22, walk):
    mk = site_markers(legs22, walk, with_rotations=False)
    mk.positions[:30, mk.names.index("mimic_ankle_r")] = np.nan  # lost for the first 30 frames
    return mk


def test_a_trc_reads_back_in_metres_z_up_with_its_gaps(tmp_path, markers):
    path = write_trc(markers, tmp_path / "walk.trc", unit="mm")
    back = load_trc(path)
    assert back.names == markers.names and back.fps == markers.fps
    np.testing.assert_allclose(back.positions, markers.positions, atol=1e-6)  # NaN where lost, in both
    assert np.isnan(back.positions[:30, markers.names.index("mimic_ankle_r")]).all()
    assert load_trc(write_trc(markers, tmp_path / "m.trc", unit="m")).positions[40, 0, 2] == pytest.approx(
        markers.positions[40, 0, 2], abs=1e-4
    )


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda lines: ["Hello"] + lines[1:], "not a TRC file"),
        (
            lambda lines: lines[:2] + [lines[2].replace("\t9\t", "\t8\t", 1)] + lines[3:],
            "names 9 markers, the header says NumMarkers 8",
        ),
        (
            lambda lines: lines[:8] + [lines[8].replace("\t", "\tabc\t", 3)] + lines[9:],
            "line 9: a coordinate must be a number",
        ),
        (lambda lines: lines[:3] + ["Time\t" + lines[3]] + lines[4:], "line 4 must start with 'Frame#'"),
        (lambda lines: lines[:7], "needs at least 2 frames"),
    ],
)
def test_malformed_trc_files_name_the_line_and_field(tmp_path, markers, edit, message):
    path = write_trc(markers, tmp_path / "bad.trc")
    path.write_text("\n".join(edit(path.read_text().splitlines())))
    with pytest.raises(MotionFormatError, match=message) as err:
        load_trc(path)
    assert "bad.trc" in str(err.value)


def test_a_trc_walk_with_a_marker_lost_at_its_start_retargets_from_where_all_are_seen(tmp_path, markers):
    """Issue 16 item 2: the ankle marker lost for the first 30 frames was held at its first
    position (4.3 cm site RMSE); now those frames are cut off with a warning and recorded."""
    write_trc(markers, tmp_path / "src" / "walk.trc")
    with pytest.warns(UserWarning, match="frames 30-1265 of 1266 kept"):
        rows = retarget_dataset(tmp_path / "src", tmp_path / "out", DatasetConfig(workers=1), progress=False)
    assert rows[0]["status"] == "done" and rows[0]["site_rmse_m"] < 0.01, rows
    motion = Motion.load(tmp_path / "out" / "walk.npz")
    assert motion.metadata["source_frames_kept"] == [30, 1266]
    assert motion.num_frames == 618  # the 1,236 frames kept, 200 Hz resampled to the body's 100 Hz


def test_markers_present_are_averaged_where_one_of_a_group_is_lost(markers):
    """A site mapped from two markers, one lost in some frames: the other's position there, not
    a gap held or interpolated over."""
    names = markers.names + ["knee_copy"]
    pos = np.concatenate([markers.positions, markers.positions[:, [2]] + 0.01], axis=1)
    pos[100:200, 2] = np.nan
    both = MarkerSet(markers.fps, names, pos).combine({"knee": ["mimic_knee_r", "knee_copy"]})
    np.testing.assert_allclose(both.positions[150, 0], markers.positions[150, 2] + 0.01)
    np.testing.assert_allclose(both.positions[50, 0], markers.positions[50, 2] + 0.005)


def test_a_frame_window_and_a_treadmill_belt(tmp_path, legs22, walk):
    """Issue 16 item 13: `--source.frames` retargets only those frames; `--source.belt-speed`
    turns a treadmill walk (the pelvis staying put) into the overground walk it stands for."""
    mk = site_markers(legs22, walk, with_rotations=False)
    pelvis = mk.names.index("mimic_pelvis")
    treadmill = mk.positions.copy()
    treadmill[..., 0] -= treadmill[:, [pelvis], 0]  # the pelvis held at x = 0: walking on a belt
    write_trc(MarkerSet(mk.fps, mk.names, treadmill), tmp_path / "src" / "belt.trc")
    speed = float((mk.positions[-1, pelvis, 0] - mk.positions[0, pelvis, 0]) / ((mk.num_frames - 1) / mk.fps))
    opts = SourceOptions(frames=(100, 500), belt_speed=speed, belt_axis="x")
    rows = retarget_dataset(tmp_path / "src", tmp_path / "out", DatasetConfig(workers=1, source=opts), progress=False)
    assert rows[0]["status"] == "done", rows
    motion = Motion.load(tmp_path / "out" / "belt.npz")
    assert motion.metadata["source_frames"] == [100, 500] and motion.metadata["belt_speed_m_s"] == speed
    assert motion.num_frames == 200  # 400 frames at 200 Hz, at the body's 100 Hz
    travelled = motion.qpos[-1, 0] - motion.qpos[0, 0]
    assert travelled == pytest.approx(speed * 399 / 200, rel=0.05)
    with pytest.raises(MotionFormatError, match="--source.frames must be FIRST END"):
        source_window(load_trc(tmp_path / "src" / "belt.trc"), SourceOptions(frames=(10, 5000)))


def test_a_folder_manifest_gives_one_file_its_own_up_axis(tmp_path, markers):
    """Issue 16 item 9: one lab's file z up among y-up ones. Without the manifest it lies on its
    side (flagged, with the up-axis hint); with `biomimic-sources.json` naming its up axis, not."""
    from biomimic.motion.markers import up_rotation

    src = tmp_path / "src"
    write_trc(markers, src / "lab_a" / "walk.trc")
    z_up = MarkerSet(markers.fps, markers.names, markers.positions @ up_rotation("y").T)
    write_trc(z_up, src / "lab_b" / "walk.trc")  # its numbers are z up, as lab B exports them
    cfg = DatasetConfig(workers=1)
    with pytest.warns(UserWarning):
        rows = {r["clip"]: r for r in retarget_dataset(src, tmp_path / "plain", cfg, progress=False)}
    assert not rows["lab_a/walk"]["flagged"] and "up-axis" in rows["lab_b/walk"]["reasons"]
    (src / "biomimic-sources.json").write_text('{"files": [{"match": "lab_b/*.trc", "up_axis": "z"}]}')
    with pytest.warns(UserWarning):
        rows = {r["clip"]: r for r in retarget_dataset(src, tmp_path / "managed", cfg, progress=False)}
    assert not rows["lab_a/walk"]["flagged"] and not rows["lab_b/walk"]["flagged"], rows
    (src / "biomimic-sources.json").write_text('{"files": [{"match": "lab_b/*", "up-axis": "z"}]}')
    with pytest.raises(MotionFormatError, match=r"files\[0\] sets \['up-axis'\]"):
        retarget_dataset(src, tmp_path / "bad", cfg, progress=False)


def _opensim_tutorial_markers(mk: MarkerSet) -> MarkerSet:
    """The walk as markers named as in OpenSim's gait2354 example data, placed in pairs about
    the joint centres (so each group's mean is the centre)."""
    at = {n.removeprefix("mimic_"): mk.positions[:, k] for k, n in enumerate(mk.names)}
    fwd, lat = np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    points = {"R.ASIS": at["pelvis"] + 0.1 * fwd - 0.12 * lat, "L.ASIS": at["pelvis"] + 0.1 * fwd + 0.12 * lat,
              "V.Sacral": at["pelvis"] - 0.2 * fwd}  # fmt: skip
    for side in "rl":
        s, out = side.upper(), (-lat if side == "r" else lat)
        points[f"{s}.Thigh.Upper"] = 2 * at[f"hip_{side}"] - points[f"{s}.ASIS"]  # the ASIS doubles as the hip's
        points[f"{s}.Knee.Lat"] = at[f"knee_{side}"] + 0.05 * out
        points[f"{s}.Knee.Med"] = at[f"knee_{side}"] - 0.05 * out
        points[f"{s}.Ankle.Lat"] = at[f"ankle_{side}"] + 0.04 * out
        points[f"{s}.Ankle.Med"] = at[f"ankle_{side}"] - 0.04 * out
        points[f"{s}.Toe.Tip"] = at[f"toe_{side}"]
    return MarkerSet(mk.fps, list(points), np.stack(list(points.values()), axis=1), None, "opensim names")


def test_opensim_example_marker_names_need_no_site_map(tmp_path, legs22, walk):
    """Issue 16 item 9: a TRC with OpenSim's example marker names (`R.ASIS`, `V.Sacral`,
    `R.Knee.Lat`, ...) retargets with the default map, as a Plug-in Gait file does."""
    src = tmp_path / "src"
    src.mkdir()
    write_trc(_opensim_tutorial_markers(site_markers(legs22, walk, with_rotations=False)), src / "walk.trc")
    # The markers lie on the body's own sites, so there is no marker offset and no subject tilt
    # to calibrate away: the pelvis is left free in calibration. Held level (the default), the
    # rebuilt walk's pelvis tilt at its standing frame goes into the offsets: 4.9 cm site RMSE.
    cfg = DatasetConfig(workers=1, source=SourceOptions(up_axis="z"), retarget=RetargetConfig(level_pelvis=False))
    [row] = retarget_dataset(src, tmp_path / "out", cfg, progress=False)
    assert row["status"] == "done", row
    assert row["site_rmse_m"] < 0.03 and row["joint_limit_violation_rate"] == 0.0, row


def test_a_plug_in_gait_pelvis_with_one_sacrum_marker_uses_it():
    from biomimic.motion.site_maps import default_map

    with_psis = ["LASI", "RASI", "LPSI", "RPSI", "RTHI"]
    assert default_map("c3d", {"pelvis"}, with_psis)["pelvis"] == ["LASI", "RASI", "LPSI", "RPSI"]
    assert default_map("c3d", {"pelvis"}, ["LASI", "RASI", "SACR"])["pelvis"] == ["LASI", "RASI", "SACR"]
    # neither: the default group stays, and its first missing point is the error (naming --source.site-map)
    assert default_map("c3d", {"pelvis"}, ["LASI", "RASI"])["pelvis"] == ["LASI", "RASI", "LPSI", "RPSI"]
