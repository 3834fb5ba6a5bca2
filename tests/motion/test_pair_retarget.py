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
