"""A seated scoot (`motion/scoot.py`, `--source.scoot-back`): the sitter moved back on its seat at
the start and slid forward to the recorded pose, the feet planted, the legs' lengths kept. A
seated recline (`--source.recline-deg`): a get-up started further reclined against the chair's
back, the trunk turned about the hip line and brought up to the recorded pose, the legs as
recorded."""

from importlib.resources import files

import mujoco
import numpy as np
import pytest

from biomimic.bodies import load_body
from biomimic.errors import MotionFormatError
from biomimic.motion.dataset import DatasetConfig, SourceOptions, retarget_dataset
from biomimic.motion.markers import MarkerSet
from biomimic.motion.motion import Motion
from biomimic.motion.scoot import forward_of, seated_recline, seated_scoot
from biomimic.motion.seat import infer_seat
from biomimic.motion.synthetic import site_markers, write_trc

BACK, SECONDS = 0.25, 1.0
DEGREES, RECLINE_SECONDS = 25.0, 1.0
LEGS = ("hip", "knee", "ankle", "toe")


@pytest.fixture(scope="module")
def humanoid():
    return load_body("humanoid")


@pytest.fixture(scope="module")
def get_up(humanoid):
    """CMU 111_11 on the humanoid: seated still for its first 1.5 s, then rising."""
    return site_markers(humanoid, Motion.load(str(files("biomimic.motion.data") / "humanoid_cmu" / "111_11.npz")))


def _at(markers: MarkerSet, site: str) -> np.ndarray:
    return markers.positions[:, markers.names.index(f"mimic_{site}")]


def test_the_body_slides_forward_from_further_back_with_the_feet_planted(get_up):
    out = seated_scoot(get_up, BACK, SECONDS)
    frames = int(SECONDS * get_up.fps)
    thigh = np.mean([np.linalg.norm(_at(get_up, f"hip_{s}")[0] - _at(get_up, f"knee_{s}")[0]) for s in "lr"])
    shift = _at(out, "pelvis") - _at(get_up, "pelvis")
    assert shift[0] @ forward_of(get_up) == pytest.approx(-BACK * thigh, abs=1e-9)
    assert shift[0, 2] == pytest.approx(0.0, abs=1e-12)  # lifted only while sliding
    assert shift[frames // 2, 2] == pytest.approx(0.05 * thigh, rel=1e-6)
    steps = np.linalg.norm(np.diff(shift[: frames + 1], axis=0), axis=1)
    assert steps.max() < 1.6 * BACK * thigh / frames  # smoothstep: at most 1.5 times the mean speed
    np.testing.assert_array_equal(out.positions[frames:], get_up.positions[frames:])
    for side in "lr":
        for site in ("ankle", "toe"):
            np.testing.assert_array_equal(_at(out, f"{site}_{side}"), _at(get_up, f"{site}_{side}"))
        for a, b in ((f"hip_{side}", f"knee_{side}"), (f"knee_{side}", f"ankle_{side}")):
            np.testing.assert_allclose(
                np.linalg.norm(_at(out, a) - _at(out, b), axis=1),
                np.linalg.norm(_at(get_up, a) - _at(get_up, b), axis=1),
                rtol=1e-9,
            )
        # the knee still bends forward, and its thigh frame turned with the thigh
        hip, knee, ankle = _at(out, f"hip_{side}"), _at(out, f"knee_{side}"), _at(out, f"ankle_{side}")
        assert ((knee - (hip + ankle) / 2) @ forward_of(get_up) > 0).all()
        h = out.names.index(f"mimic_hip_{side}")
        was = _at(get_up, f"knee_{side}")[0] - _at(get_up, f"hip_{side}")[0]
        turned = out.rotations[0, h] @ get_up.rotations[0, h].T @ was
        now = knee[0] - hip[0]
        np.testing.assert_allclose(turned / np.linalg.norm(turned), now / np.linalg.norm(now))
    assert out.metadata["scoot"] == {"back_thigh_lengths": BACK, "seconds": SECONDS, "lift_thigh_lengths": 0.05}


def test_a_hip_walk_turns_the_body_about_the_hip_that_stays_down(get_up):
    """With `swing_deg` the pelvis turns about one hip, the other lifted and swung forward, then
    the mirror; the feet stay planted and the legs keep their lengths as in a slide."""
    slide = seated_scoot(get_up, BACK, SECONDS)
    walk = seated_scoot(get_up, BACK, SECONDS, swing_deg=20.0)
    frames = int(SECONDS * get_up.fps)
    phase = np.arange(frames) / frames
    swing = np.sin(np.pi * phase) * np.sin(2 * np.pi * phase)
    for t, pivot, swung in ((int(np.argmax(swing)), "r", "l"), (int(np.argmin(swing)), "l", "r")):
        np.testing.assert_allclose(_at(walk, f"hip_{pivot}")[t], _at(slide, f"hip_{pivot}")[t], atol=1e-12)
        ahead = (_at(walk, f"hip_{swung}")[t] - _at(slide, f"hip_{swung}")[t]) @ forward_of(get_up)
        assert ahead > 0.02, (t, ahead)  # swung forward
        assert _at(walk, f"hip_{swung}")[t, 2] > _at(slide, f"hip_{swung}")[t, 2] + 0.01  # and lifted
        line = [_at(m, "hip_l")[t] - _at(m, "hip_r")[t] for m in (slide, walk)]
        yaw = np.degrees(
            np.arccos(line[0][:2] @ line[1][:2] / np.linalg.norm(line[0][:2]) / np.linalg.norm(line[1][:2]))
        )
        assert yaw == pytest.approx(20.0 * abs(swing[t]), rel=0.1)  # the roll turns the line's projection too
    np.testing.assert_array_equal(walk.positions[frames:], get_up.positions[frames:])
    for side in "lr":
        np.testing.assert_array_equal(_at(walk, f"ankle_{side}"), _at(get_up, f"ankle_{side}"))
        np.testing.assert_allclose(
            np.linalg.norm(_at(walk, f"hip_{side}") - _at(walk, f"knee_{side}"), axis=1),
            np.linalg.norm(_at(get_up, f"hip_{side}") - _at(get_up, f"knee_{side}"), axis=1),
            rtol=1e-9,
        )
    assert walk.metadata["scoot"]["swing_deg"] == 20.0


@pytest.mark.parametrize(
    "change, edit, kwargs, message",
    [
        (seated_scoot, None, {"back": 0.25, "seconds": 10.0}, "scoot is longer than the clip"),
        (seated_scoot, None, {"back": 3.0, "seconds": 1.0}, r"[lr] leg: a seated scoot stretches a leg straight"),
        (seated_scoot, None, {"back": -0.1, "seconds": 1.0}, "needs back > 0"),
        (seated_scoot, None, {"back": 0.25, "seconds": 1.0, "swings": 0}, "swings >= 1"),
        (seated_scoot, "mimic_knee_r", {"back": 0.25, "seconds": 1.0}, "needs the knee_r site"),
        (seated_recline, None, {"degrees": 25.0, "seconds": 10.0}, "recline is longer than the clip"),
        (seated_recline, None, {"degrees": 0.0, "seconds": 1.0}, "0 < degrees < 60"),
        (seated_recline, None, {"degrees": 75.0, "seconds": 1.0}, "0 < degrees < 60"),
        (seated_recline, "mimic_hip_l", {"degrees": 25.0, "seconds": 1.0}, "needs the hip_l site"),
    ],
)
def test_a_seated_start_that_cannot_be_made_is_named(get_up, change, edit, kwargs, message):
    markers = get_up
    if edit is not None:
        keep = [i for i, n in enumerate(get_up.names) if n != edit]
        markers = MarkerSet(get_up.fps, [get_up.names[i] for i in keep], get_up.positions[:, keep], None, "rise.trc")
    with pytest.raises(MotionFormatError, match=message):
        change(markers, **kwargs)


def test_retargeting_with_a_scoot_moves_the_seated_start_back_and_keeps_the_rise(tmp_path, humanoid, get_up):
    """Through `biomimic retarget` (`--source.scoot-back`, a hip walk): the same source with and
    without."""
    write_trc(MarkerSet(get_up.fps, get_up.names, get_up.positions), tmp_path / "src" / "rise.trc")
    motions = {}
    for back in (0.0, BACK):
        swing = {"scoot_swing_deg": 20.0, "scoot_roll_per_yaw": 1.5} if back else {}
        opts = SourceOptions(scoot_back=back, scoot_seconds=SECONDS, **swing)
        cfg = DatasetConfig(body="humanoid", workers=1, source=opts)
        rows = retarget_dataset(tmp_path / "src", tmp_path / f"out{back}", cfg, progress=False)
        assert rows[0]["status"] == "done", rows
        motions[back] = Motion.load(tmp_path / f"out{back}" / "rise.npz")
    plain, scooted = motions[0.0], motions[BACK]
    thigh = np.linalg.norm(_at(get_up, "hip_l")[0] - _at(get_up, "knee_l")[0])
    back = (scooted.qpos[0, :3] - plain.qpos[0, :3]) @ forward_of(get_up)
    assert back == pytest.approx(-BACK * thigh, abs=0.02)
    ankles = [humanoid.model.site(f"mimic_ankle_{s}").id for s in "lr"]
    ids = list(humanoid.mimic_site_ids)
    rows = [ids.index(a) for a in ankles]
    np.testing.assert_allclose(scooted.site_pos[0, rows], plain.site_pos[0, rows], atol=0.01)
    after = int(1.2 * SECONDS * plain.fps)
    np.testing.assert_allclose(scooted.site_pos[after:], plain.site_pos[after:], atol=0.01)
    assert scooted.metadata["scoot"] == {
        "back_thigh_lengths": BACK, "seconds": SECONDS, "lift_thigh_lengths": 0.05, "swing_deg": 20.0, "swings": 1,
        "roll_per_yaw": 1.5,
    }  # fmt: skip
    assert "scoot" not in plain.metadata


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))))


def test_the_trunk_starts_reclined_about_the_hip_line_and_comes_up_with_the_legs_as_recorded(get_up):
    out = seated_recline(get_up, DEGREES, RECLINE_SECONDS)
    frames = int(RECLINE_SECONDS * get_up.fps)
    pivot = 0.5 * (_at(get_up, "hip_l") + _at(get_up, "hip_r"))
    for site in ("neck", "head", "spine2", "torso"):  # in the sagittal plane: turned the full angle
        was, now = _at(get_up, site)[0] - pivot[0], _at(out, site)[0] - pivot[0]
        assert _angle(was, now) == pytest.approx(DEGREES, abs=1.0), site
        np.testing.assert_allclose(np.linalg.norm(now), np.linalg.norm(was), rtol=1e-9)
    back = (_at(out, "neck")[0] - _at(get_up, "neck")[0]) @ forward_of(get_up)
    assert back < -0.1  # reclined, not bent forward
    neck_was, neck_now = _at(get_up, "neck") - pivot, _at(out, "neck") - pivot
    turned = np.array([_angle(neck_was[t], neck_now[t]) for t in range(frames)])
    assert turned[frames // 2] == pytest.approx(DEGREES / 2, abs=1.0)  # smoothstep's middle
    assert (np.diff(turned) <= 1e-6).all()  # coming up, never going back
    for site in LEGS:
        for side in "lr":
            np.testing.assert_array_equal(_at(out, f"{site}_{side}"), _at(get_up, f"{site}_{side}"))
    np.testing.assert_array_equal(out.positions[frames:], get_up.positions[frames:])
    pelvis = out.names.index("mimic_pelvis")
    assert _angle(out.rotations[0, pelvis][:, 2], get_up.rotations[0, pelvis][:, 2]) == pytest.approx(DEGREES, abs=0.5)
    assert out.metadata["recline"] == {"degrees": DEGREES, "seconds": RECLINE_SECONDS}


def test_retargeting_with_a_recline_tilts_the_pelvis_back_at_the_start_and_keeps_the_rise(tmp_path, humanoid, get_up):
    """Through `biomimic retarget` (`--source.recline-deg`): the same source with and without."""
    write_trc(MarkerSet(get_up.fps, get_up.names, get_up.positions), tmp_path / "src" / "rise.trc")
    motions = {}
    for degrees in (0.0, DEGREES):
        opts = SourceOptions(recline_deg=degrees, recline_seconds=RECLINE_SECONDS)
        cfg = DatasetConfig(body="humanoid", workers=1, source=opts)
        rows = retarget_dataset(tmp_path / "src", tmp_path / f"out{degrees}", cfg, progress=False)
        assert rows[0]["status"] == "done", rows
        motions[degrees] = Motion.load(tmp_path / f"out{degrees}" / "rise.npz")
    plain, reclined = motions[0.0], motions[DEGREES]
    ids = list(humanoid.mimic_site_ids)
    rows = [ids.index(humanoid.model.site(f"mimic_{s}_{side}").id) for s in ("knee", "ankle") for side in "lr"]
    np.testing.assert_allclose(reclined.site_pos[:, rows], plain.site_pos[:, rows], atol=0.02)
    neck = ids.index(humanoid.model.site("mimic_neck").id)
    assert (reclined.site_pos[0, neck] - plain.site_pos[0, neck]) @ forward_of(get_up) < -0.1
    after = int(1.2 * RECLINE_SECONDS * plain.fps)
    np.testing.assert_allclose(reclined.site_pos[after:], plain.site_pos[after:], atol=0.01)
    assert reclined.metadata["recline"] == {"degrees": DEGREES, "seconds": RECLINE_SECONDS}
    assert "recline" not in plain.metadata
    _the_chair_back_stays_out_of_the_reclined_head(humanoid, plain, reclined)


def _the_chair_back_stays_out_of_the_reclined_head(humanoid, plain: Motion, reclined: Motion) -> None:
    """`add-seat`'s backrest stands where the trunk is furthest back; reclined, the head reaches
    further back below the backrest's top, and the back moves past it rather than into it."""
    backs = {}
    for name, motion in (("plain", plain), ("reclined", reclined)):
        seat = infer_seat(motion, humanoid.model, forward_axis=humanoid.info.forward_axis)
        scene = load_body("humanoid", None, tuple(seat.boxes("seat")))
        back = scene.model.geom("seat_back").id
        data = mujoco.MjData(scene.model)
        head = [g for g in range(scene.model.ngeom) if scene.model.body(int(scene.model.geom_bodyid[g])).name == "head"]
        for frame in range(int(RECLINE_SECONDS * motion.fps)):
            data.qpos[:] = motion.qpos[frame]
            mujoco.mj_kinematics(scene.model, data)
            for g in head:
                assert mujoco.mj_geomDistance(scene.model, data, g, back, 0.5, None) > -1e-6, (name, frame)
        backs[name] = seat.back
    forward = forward_of(site_markers(humanoid, plain))
    assert (np.array(backs["reclined"][1][:2]) - np.array(backs["plain"][1][:2])) @ forward[:2] < -0.05
