"""HHI-Assist trials (one CSV per person, the role in the file name) into PairMotions, on files
the tests write from the generated help-up pair, and their errors."""

import json

import numpy as np
import pytest

from biomimic.cli import main
from biomimic.errors import MotionFormatError
from biomimic.motion.help_up import help_up_pair
from biomimic.motion.hhi_assist import find_trials, load_points_csv, role_of
from biomimic.motion.markers import up_rotation
from biomimic.motion.pair import PairMotion
from biomimic.motion.site_maps import BVH

# The help-up pair's sites under the BVH skeleton's joint names the loader maps by.
JOINT_OF_SITE = {f"mimic_{key}": names[0] for key, names in BVH.items()}


def write_person(path, motion, fps, up="y", mutate=None):
    """One person as HHI-Assist's CSV: time, then x, y, z per joint (metres, `up` up), with an
    end-site column the loader must carry along."""
    keep = [i for i, n in enumerate(motion.site_names) if n in JOINT_OF_SITE]
    names = [JOINT_OF_SITE[motion.site_names[i]] for i in keep] + ["HeadEnd"]
    world = np.concatenate([motion.site_pos[:, keep], motion.site_pos[:, [-1]] + [0, 0, 0.1]], axis=1)
    points = world @ up_rotation(up)  # world = file @ R.T
    header = ["Time"] + [f"{n}_{a}" for n in names for a in "xyz"]
    rows = [[f"{f / fps:.6f}"] + [f"{v:.6f}" for v in frame.ravel()] for f, frame in enumerate(points)]
    if mutate:
        mutate(rows)
    path.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")


@pytest.fixture(scope="module")
def pair_folder(tmp_path_factory):
    pair, _ = help_up_pair()
    folder = tmp_path_factory.mktemp("hhi") / "AA-RM"
    folder.mkdir()
    write_person(folder / "Help_up_01 AA(CG)_50.csv", pair.motions["supporter"], pair.fps)
    write_person(folder / "Help_up_01 RM(CR)_50.csv", pair.motions["recipient"], pair.fps)
    return folder, pair


def test_roles_come_from_the_file_names(tmp_path):
    assert role_of(tmp_path / "x_CG.csv") == "supporter"
    assert role_of(tmp_path / "Trial 3 AB(CR)_50.bvh") == "recipient"
    for name in ("trial.csv", "x_CG_CR.csv"):
        with pytest.raises(MotionFormatError, match="must name one role"):
            role_of(tmp_path / name)


def test_points_keep_time_names_and_the_up_axis(pair_folder):
    folder, pair = pair_folder
    markers = load_points_csv(folder / "Help_up_01 AA(CG)_50.csv")
    assert markers.fps == pytest.approx(pair.fps)
    assert markers.names[0] == "Hips" and markers.names[-1] == "HeadEnd"
    hips = pair.motions["supporter"].site_pos[:, 0]
    np.testing.assert_allclose(markers.positions[:, 0], hips, atol=1e-5)


def test_a_trial_becomes_a_pair_with_its_placement(pair_folder, tmp_path):
    folder, pair = pair_folder
    out = tmp_path / "out"
    sized = [f"--{role}-body={pair.motions[role].body}" for role in ("supporter", "recipient")]  # their sizes
    assert main(["import-hhi-assist", str(folder.parent), "--out", str(out), *sized]) == 0
    [row] = json.loads((out / "summary.json").read_text())
    assert row["status"] == "ok" and row["trial"] == "AA-RM__Help_up_01"
    got = PairMotion.load(out / f"{row['trial']}.npz")
    assert got.metadata["source"] == "HHI-Assist" and "(CR)" in got.metadata["files"]["recipient"]
    for role in got.roles:  # each person on their own sites, where the capture put them
        source = pair.motions[role].site_pos[:, 0]
        n = min(len(source), got.num_frames)
        assert np.abs(got.motions[role].site_pos[:n, 0] - source[:n]).max() < 0.05, role
    assert row["max_root_distance_drift_m"] < 0.05
    assert got.contact_names, "the source's hands meet: contact is annotated"


def test_files_that_do_not_make_trials_are_named(pair_folder, tmp_path):
    _, pair = pair_folder
    write_person(tmp_path / "Help_up_02 AA(CG).csv", pair.motions["supporter"], pair.fps)
    with pytest.raises(MotionFormatError, match="1 files; each trial has two"):
        find_trials(tmp_path)
    write_person(tmp_path / "Help_up_03 AA(CG).csv", pair.motions["supporter"], pair.fps)
    with pytest.raises(MotionFormatError, match="do not name one caregiver"):
        find_trials(tmp_path)


@pytest.mark.parametrize(
    ("mutate", "up", "match"),
    [
        (lambda rows: rows[4].__setitem__(5, "abc"), "y", r"line 6, column 'LeftUpLeg_y': not a number: 'abc'"),
        (lambda rows: rows[3].pop(), "y", "line 5 has"),
        (lambda rows: rows[2].__setitem__(0, rows[1][0]), "y", "time column .* must increase .*line 4"),
        (None, "z", "the head is not above the hips"),
    ],
)
def test_malformed_files_are_errors_naming_the_place(pair_folder, tmp_path, mutate, up, match):
    _, pair = pair_folder
    path = tmp_path / "t_CG.csv"
    write_person(path, pair.motions["supporter"], pair.fps, mutate=mutate)  # y up
    with pytest.raises(MotionFormatError, match=match):
        load_points_csv(path, up_axis=up)


def test_a_bad_header_is_named(tmp_path):
    path = tmp_path / "t_CR.csv"
    path.write_text("Time,Hips_x,Hips_y,Spine_z\n0,1,2,3\n0.1,1,2,3\n")
    with pytest.raises(MotionFormatError, match=r"columns 2-4 \(Hips_x, Hips_y, Spine_z\)"):
        load_points_csv(path)


def test_a_failed_trial_loses_nothing_of_the_others(pair_folder, tmp_path):
    folder, pair = pair_folder
    src = tmp_path / "src"
    src.mkdir()
    for f in folder.iterdir():  # the good trial, shortened to 20 frames
        (src / f.name).write_text("".join(f.read_text().splitlines(keepends=True)[:21]))
    write_person(src / "Broken_CG.csv", pair.motions["supporter"], pair.fps)
    (src / "Broken_CR.csv").write_text("Time,Hips_x,Hips_y,Hips_z\n0,1,2,3\n0.1,1,2\n")
    out = tmp_path / "out"
    assert main(["import-hhi-assist", str(src), "--out", str(out)]) == 1
    rows = {r["trial"]: r for r in json.loads((out / "summary.json").read_text())}
    assert rows["Broken"]["status"] == "error" and "line 3 has 3 fields" in rows["Broken"]["error"]
    assert rows["Help_up_01"]["status"] == "ok" and (out / "Help_up_01.npz").exists()
