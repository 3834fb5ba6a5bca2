"""Pair retargeting of the generated help-up pair: both people back onto their own humanoids,
in one world frame, with the pair's quality report."""

import pytest

from biomimic.motion.help_up import Seat, help_up_pair
from biomimic.motion.markers import MarkerSet
from biomimic.motion.pair_retarget import retarget_pair


@pytest.fixture(scope="module")
def retargeted():
    pair, seat = help_up_pair()
    people = {
        role: (MarkerSet(pair.fps, m.site_names, m.site_pos.copy(), source=f"help_up/{role}"), m.body, None)
        for role, m in pair.motions.items()
    }
    return retarget_pair(people, pair.contact_names, pair.contacts, boxes={"seat": seat.box()})


def test_each_person_lands_on_their_sites(retargeted):
    pair, report = retargeted
    assert pair.roles == ["supporter", "recipient"]
    for role in pair.roles:
        assert report[role]["site_rmse_m"] < 0.02, (role, report[role])


def test_the_pair_keeps_contact_and_placement_without_interpenetration(retargeted):
    _, report = retargeted
    pair_report = report["pair"]
    assert pair_report["max_interpenetration_m"] < 0.01
    assert all(gap < 0.03 for gap in pair_report["max_contact_gap_m"].values()), pair_report
    assert pair_report["max_root_distance_drift_m"] < 0.02


def test_seat_metadata_round_trips():
    pair, seat = help_up_pair()
    assert Seat.of(pair) == seat


def test_an_inter_x_pair_through_retarget_pair(tmp_path):
    """Inter-X's layout: one SMPL-X parameter file per person (P1.npz, P2.npz), 120 fps, y up,
    read with the user's own SMPL-X model (here one the tests write); the pair keeps its
    capture's placement."""
    import json

    import numpy as np

    from biomimic.cli import main
    from biomimic.motion.pair import PairMotion
    from biomimic.motion.synthetic import write_smpl_like_model

    model = write_smpl_like_model(tmp_path / "SMPLX_NEUTRAL.npz", "SMPLX")
    T = 60
    for name, x in (("P1", 0.0), ("P2", 1.0)):  # y up: the second person 1 m along x
        np.savez(
            tmp_path / f"{name}.npz",
            root_orient=np.zeros((T, 3)), pose_body=np.zeros((T, 63)), trans=np.tile([x, 0.0, 0.0], (T, 1)),
            betas=np.zeros(10), gender=np.array("neutral"), mocap_frame_rate=np.array(120.0),
        )  # fmt: skip
    out = tmp_path / "pair.npz"
    args = ["retarget-pair", str(tmp_path / "P1.npz"), str(tmp_path / "P2.npz"), "--out", str(out)]
    assert main([*args, "--source.smpl-model", str(model), "--source.up-axis", "y"]) == 0
    pair = PairMotion.load(out)
    assert pair.fps == 30.0 and pair.num_frames == T // 4
    gap = pair.motions["recipient"].qpos[:, 0] - pair.motions["supporter"].qpos[:, 0]
    np.testing.assert_allclose(gap, 1.0, atol=0.05)
    assert json.loads(out.with_suffix(".quality.json").read_text())["pair"]["max_root_distance_drift_m"] < 0.05
