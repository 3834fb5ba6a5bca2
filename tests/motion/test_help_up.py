"""The generated help-up pair is physically plausible: planted feet, hands together through the
lift, the seat carrying the recipient until lift-off, no interpenetration, standing at the end."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from biomimic.bodies.scene import build_scene
from biomimic.motion.help_up import HAND_GAP, PHASES, RECIPIENT, SUPPORTER, Seat, help_up_pair
from biomimic.motion.motion import Motion


@pytest.fixture(
    scope="module", params=[(0.60, 1.0), (0.55, 1.2), (0.65, 0.85)], ids=["bundled", "near-slow", "far-fast"]
)
def pair(request):
    """The bundled pair, and the two extreme variants `help_up_variants` draws between."""
    stance, tempo = request.param
    return help_up_pair(stance=stance, tempo=tempo)[0]


def _tempo(pair) -> float:
    return pair.metadata["tempo"]


def _site(motion, name):
    return motion.site_pos[:, motion.site_names.index(name)]


def test_a_valid_pair_on_one_clock(pair):
    assert pair.roles == ["supporter", "recipient"] and pair.fps == 30.0
    assert pair.num_frames == round(30 * _tempo(pair) * sum(PHASES.values()))
    assert pair.motions["recipient"].body == RECIPIENT and pair.motions["supporter"].body == SUPPORTER


def test_feet_stay_planted(pair):
    rec, sup = pair.motions["recipient"], pair.motions["supporter"]
    for site in ("mimic_ankle_l", "mimic_ankle_r", "mimic_toe_l", "mimic_toe_r"):
        drift = np.abs(_site(rec, site) - _site(rec, site)[0]).max()
        assert drift < 1e-3, site  # the recipient never moves its feet
    before_step = int(30 * _tempo(pair) * (sum(PHASES.values()) - PHASES["step"]))
    for site in ("mimic_ankle_l", "mimic_ankle_r"):
        path = _site(sup, site)
        assert np.abs(path[:before_step] - path[0]).max() < 1e-3  # planted while it holds and pulls
        assert 0.3 < path[-1, 0] - path[0, 0] < 0.4  # then it steps back 0.35 m
        speed = np.linalg.norm(np.diff(path, axis=0), axis=1) * 30
        assert (speed[before_step:] < 1e-3).sum() > 0.3 * len(speed[before_step:])  # one foot at a time


def test_hands_are_together_where_the_pair_says_so(pair):
    sup, rec = pair.motions["supporter"], pair.motions["recipient"]
    held = pair.contacts
    assert pair.contact_names == ["supporter/hand_r-recipient/hand_l", "supporter/hand_l-recipient/hand_r"]
    assert held[:, 0].sum() > 60  # two seconds and more
    for k, (mine, theirs) in enumerate(
        (("mimic_fingers_r", "mimic_fingers_l"), ("mimic_fingers_l", "mimic_fingers_r"))
    ):
        gap = np.linalg.norm(_site(sup, mine) - _site(rec, theirs), axis=1)
        assert gap[held[:, k]].max() < HAND_GAP + 0.005  # palm on palm
        assert gap[~held[:, k]].max() > 0.1  # and apart before the reach ends and after the release


def test_the_seat_carries_the_recipient_until_lift_off_and_the_recipient_stands(pair):
    rec = pair.motions["recipient"]
    seat = Seat.of(pair)
    t = np.arange(pair.num_frames) / pair.fps
    hip = rec.qpos[:, 2]
    seated = t < (PHASES["reach"] + PHASES["lean"]) * _tempo(pair)
    assert np.abs(hip[seated] - hip[0]).max() < 0.01 and hip[0] - seat.height < 0.12
    assert hip[-1] > 0.9 * (hip.max())  # standing at the end
    assert pair.metadata["seat_lift_off_s"] < t[np.argmax(hip > hip[0] + 0.05)] + 0.5


def test_no_interpenetration(pair):
    """Replayed in one scene with both bodies and the seat: no two geoms of the two people, of a
    person and the seat, or of a person and the floor overlap by more than a centimetre."""
    seat = Seat.of(pair)
    scene = build_scene({"supporter": SUPPORTER, "recipient": RECIPIENT}, boxes={"seat": seat.box()})
    m = scene.model
    d = mujoco.MjData(m)
    sup, rec = (scene.entities[r] for r in ("supporter", "recipient"))
    deepest = {}
    for f in range(pair.num_frames):
        d.qpos[sup.qpos] = pair.motions["supporter"].qpos[f]
        d.qpos[rec.qpos] = pair.motions["recipient"].qpos[f]
        mujoco.mj_forward(m, d)
        for c in d.contact[: d.ncon]:
            owners = tuple(
                sorted(m.body(m.body_rootid[m.geom_bodyid[g]]).name.split("/")[0] for g in (c.geom1, c.geom2))
            )
            deepest[owners] = max(deepest.get(owners, 0.0), -c.dist)
    assert deepest.get(("recipient", "supporter"), 0.0) < 0.01
    assert max((v for k, v in deepest.items() if "world" in k), default=0.0) < 0.01, deepest


def test_held_hands_touch_the_partners_hand(pair):
    """Where the pair has contact, each supporter hand is within 3 cm of the recipient's hand
    (nearest surfaces, fingers or palm)."""
    scene = build_scene({"supporter": SUPPORTER, "recipient": RECIPIENT})
    m = scene.model
    d = mujoco.MjData(m)
    sup, rec = (scene.entities[r] for r in ("supporter", "recipient"))
    fromto = np.zeros(6)
    for f in np.flatnonzero(pair.contacts[:, 0])[::5]:
        d.qpos[sup.qpos] = pair.motions["supporter"].qpos[f]
        d.qpos[rec.qpos] = pair.motions["recipient"].qpos[f]
        mujoco.mj_forward(m, d)
        for mine, theirs in (("r", "l"), ("l", "r")):
            geom = lambda name: m.geom(name).id  # noqa: E731
            near = min(
                mujoco.mj_geomDistance(
                    m, d, geom(f"supporter/{mine}_{a}_geom"), geom(f"recipient/{theirs}_{b}_geom"), 0.5, fromto
                )
                for a in ("hand", "wrist")
                for b in ("hand", "wrist")
            )
            assert near < 0.03, (f, mine, near)


def test_each_role_alone_on_one_body_is_bundled_as_the_code_makes_it(tmp_path):
    """The prior's clips of the two roles: both on the default humanoid, the recipient with its
    seat under its thighs at the first frame and the supporter with none; the bundled library is
    what `write_roles_library` writes today (regenerate it with `make-help-up --roles-alone`)."""
    from biomimic.motion.help_up import write_roles_library
    from biomimic.motion.library import load_motions

    made = {Path(p).stem: Motion.load(p) for p in write_roles_library(tmp_path, "humanoid")}
    assert sorted(made) == ["help_up_recipient_alone", "help_up_supporter_alone"]
    rec, sup = made["help_up_recipient_alone"], made["help_up_supporter_alone"]
    assert rec.body == sup.body == "humanoid" and rec.num_frames == sup.num_frames
    assert Seat.of(sup) is None
    seat = Seat.of(rec)
    assert seat.x_min < rec.qpos[0, 0] < seat.x_max and 0.0 < rec.qpos[0, 2] - seat.height < 0.12
    bundled = {m.metadata["name"]: m for m in load_motions("help_up_roles", "humanoid")}
    assert sorted(bundled) == sorted(made)
    for name, motion in made.items():
        np.testing.assert_allclose(bundled[name].qpos, motion.qpos, atol=1e-6, err_msg=name)
        assert bundled[name].metadata.get("seat") == motion.metadata.get("seat")


def test_held_out_role_clips_come_from_the_variants(tmp_path):
    """`make-help-up --roles-alone humanoid --variants N`: the roles of clips the prior never saw,
    timed as their variants are."""
    from biomimic.cli import main
    from biomimic.motion.help_up import variant_settings

    assert main(["make-help-up", str(tmp_path), "--roles-alone", "humanoid", "--variants", "1", "--seed", "7"]) == 0
    ((stance, tempo, name),) = variant_settings(1, 7)
    files = (tmp_path / "train.txt").read_text().split()
    assert files == [f"{name}_recipient_alone.npz", f"{name}_supporter_alone.npz"]
    clip = Motion.load(tmp_path / files[0])
    assert clip.num_frames == round(30 * tempo * sum(PHASES.values())) and clip.metadata["stance_m"] == stance
