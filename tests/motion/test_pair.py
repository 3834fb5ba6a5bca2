"""PairMotion: two people on one clock, saved and validated like a Motion."""

import dataclasses

import numpy as np
import pytest

from biomimic.errors import MotionFormatError
from biomimic.motion.library import load_motion
from biomimic.motion.pair import PairMotion


def _pair(**kw) -> PairMotion:
    a = load_motion("walk", "legs22")
    qpos = a.qpos.copy()
    qpos[:, 1] += 1.0  # the partner a metre to the left, same walk
    b = dataclasses.replace(a, qpos=qpos, site_pos=None)
    contacts = np.zeros((a.num_frames, 1), dtype=bool)
    contacts[10:20] = True
    args = {"contact_names": ["supporter/hand_r-recipient/hand_l"], "contacts": contacts, "metadata": {"clip": "t"}}
    return PairMotion({"supporter": a, "recipient": b}, **{**args, **kw})


def test_round_trip(tmp_path):
    pair = _pair()
    back = PairMotion.load(pair.save(tmp_path / "p.npz"))
    assert back.roles == ["supporter", "recipient"] and back.metadata == {"clip": "t"}
    np.testing.assert_array_equal(back.motions["recipient"].qpos, pair.motions["recipient"].qpos)
    np.testing.assert_array_equal(back.contacts, pair.contacts)
    assert back.contact_names == pair.contact_names and back.fps == pair.fps


def test_invalid_pairs_are_named():
    walk = load_motion("walk", "legs22")
    short = dataclasses.replace(walk, qpos=walk.qpos[:50], qvel=walk.qvel[:50], site_pos=None, stance=None)
    with pytest.raises(MotionFormatError, match="one clock"):
        PairMotion({"supporter": walk, "recipient": short})
    with pytest.raises(MotionFormatError, match="two people"):
        PairMotion({"supporter": walk})
    with pytest.raises(MotionFormatError, match="contacts must be bool of shape"):
        _pair(contacts=np.zeros((3, 1), dtype=bool))
    with pytest.raises(MotionFormatError, match="role/part-role/part"):
        _pair(contact_names=["helper/hand-recipient/hand"])


def test_a_damaged_file_is_a_format_error_naming_it(tmp_path):
    path = _pair().save(tmp_path / "p.npz")
    data = dict(np.load(path))
    data["recipient/qpos"][5, 2] = np.nan
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(MotionFormatError, match=r"bad.npz\[recipient\].*frame 5"):
        PairMotion.load(tmp_path / "bad.npz")
    (tmp_path / "junk.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(MotionFormatError, match="junk.npz"):
        PairMotion.load(tmp_path / "junk.npz")
    load_motion("walk", "legs22").save(tmp_path / "single.npz")
    with pytest.raises(MotionFormatError, match="pair_schema_version"):
        PairMotion.load(tmp_path / "single.npz")
