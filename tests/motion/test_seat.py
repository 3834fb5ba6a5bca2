"""Seats beside motions: inferred under CMU's get-up (the seat top under the pelvis and thighs,
touched by nothing else), stored and read as metadata with named errors, laid out on their own
patch of floor in a library's one world, and sat on in the simulator."""

import dataclasses
import hashlib
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from biomimic.bodies import load_body
from biomimic.cli import main
from biomimic.errors import ConfigError, MotionFormatError
from biomimic.motion import Motion
from biomimic.motion.seat import (
    PATCH_SPACING,
    SEAT_DEPTH,
    SEAT_WIDTH,
    SITTING_BODIES,
    TRUNK_BODIES,
    Seat,
    infer_seat,
    lay_out,
)
from biomimic.tasks import ImitationConfig, make_task

LIBRARY = Path(__file__).parents[2] / "src/biomimic/motion/data/humanoid_cmu"
SCOOTS = LIBRARY.with_name("humanoid_cmu_scoot")  # 111_11 made to scoot forward first


def _unseated(name: str) -> Motion:
    m = Motion.load((LIBRARY if (LIBRARY / f"{name}.npz").exists() else SCOOTS) / f"{name}.npz")
    return dataclasses.replace(m, metadata={k: v for k, v in m.metadata.items() if k != "seat"})


def _seat_contacts(model, data, seat: int) -> dict[str, float]:
    """Body name -> deepest contact distance with the seat geom (negative: penetration)."""
    out = {}
    for c in data.contact[: data.ncon]:
        if seat in (c.geom1, c.geom2):
            other = c.geom2 if c.geom1 == seat else c.geom1
            name = model.body(int(model.geom_bodyid[other])).name
            out[name] = min(out.get(name, np.inf), c.dist)
    return out


@pytest.mark.parametrize("clip", ["111_11", "111_10", *sorted(p.stem for p in SCOOTS.glob("*.npz"))])
def test_the_inferred_chair_holds_the_seated_frames_and_touches_nothing_else(clip):
    """Over every frame nothing goes into the seat or its back; the pelvis and thighs meet the
    seat's top and the trunk its back (within 1 mm, MuJoCo's own contacts with a 1 mm margin);
    no hand, wrist or elbow touches either: in these clips the hands hang beside the thighs and
    reach in front of the seat below its top, and its sides are drawn in for them."""
    motion = _unseated(clip)
    body = load_body("humanoid")
    seat = infer_seat(motion, body.model, forward_axis=body.info.forward_axis)
    assert 0.3 < seat.height < 0.5  # a chair scaled to a 1.75 m person
    if clip in ("111_11", "111_10"):  # as recorded: a seat drawn in for the hands (a scoot may not need it)
        assert seat.x_max - seat.x_min < SEAT_DEPTH or seat.width < SEAT_WIDTH
    scene = load_body("humanoid", None, tuple(seat.boxes("seat")))
    data = mujoco.MjData(scene.model)
    parts = {"seat": set(SITTING_BODIES), "seat_back": set(TRUNK_BODIES)}
    for name in parts:
        scene.model.geom_margin[scene.model.geom(name).id] = 1e-3
    touched, nearest = {n: set() for n in parts}, dict.fromkeys(parts, np.inf)
    for frame in range(motion.num_frames):
        data.qpos[:] = motion.qpos[frame]
        mujoco.mj_forward(scene.model, data)
        for name in parts:
            contacts = _seat_contacts(scene.model, data, scene.model.geom(name).id)
            assert all(d > -1e-6 for d in contacts.values()), f"frame {frame} goes into the {name}: {contacts}"
            touched[name] |= set(contacts)
            nearest[name] = min([nearest[name], *contacts.values()])
    for name, allowed in parts.items():
        assert touched[name] and touched[name] <= allowed, (name, touched[name])
        assert nearest[name] < 1e-3  # the top meets the lowest seated point over it; the back, the trunk


def test_without_a_heading_the_seat_has_no_back():
    assert infer_seat(_unseated("111_11"), load_body("humanoid").model).back is None


def test_a_motion_that_does_not_start_seated_gets_no_seat():
    with pytest.raises(MotionFormatError, match="02_02: does not start seated"):
        infer_seat(Motion.load(LIBRARY / "02_02.npz"), load_body("humanoid").model)


@pytest.mark.parametrize(
    "meta,match",
    [
        ({"height": 0.4, "width": 0.4}, "must hold height"),
        ({"height": 0.4, "x": [0.3, 0.1], "width": 0.4}, "no volume"),
        ({"height": 0.4, "x": [0.1, 0.3], "width": 0.4, "back": [[0, 0], [1, 1]]}, "must hold height"),
        ({"height": 0.4, "x": [0.1, 0.3], "width": 0.4, "back": [[0, 0, 1], [1, 1, 0.5]]}, "no volume"),
    ],
)
def test_a_malformed_seat_is_named(meta, match):
    motion = dataclasses.replace(_unseated("111_11"), metadata={"name": "clip7", "seat": meta})
    with pytest.raises(MotionFormatError, match=f"clip7: metadata 'seat' .*{match}|{match}"):
        Seat.of(motion)


def test_seated_clips_get_their_own_patch_and_the_others_stay():
    walk, rise = Motion.load(LIBRARY / "02_02.npz"), Motion.load(LIBRARY / "111_11.npz")
    placed, boxes = lay_out([walk, rise])
    assert placed[0] is walk
    np.testing.assert_allclose(placed[1].qpos[:, 0], rise.qpos[:, 0] + PATCH_SPACING)
    np.testing.assert_allclose(placed[1].qpos[:, 1:], rise.qpos[:, 1:])
    (name, box), (back_name, back) = boxes  # fmt: skip
    seat = Seat.of(rise)
    assert name == "seat1" and box.center[0] == pytest.approx(0.5 * (seat.x_min + seat.x_max) + PATCH_SPACING)
    assert back_name == "seat1_back" and back.center[0] == pytest.approx(box.center[0])
    assert lay_out([walk]) == ([walk], ())


def test_a_tracking_task_sits_its_seated_clip_on_the_seat():
    cfg = ImitationConfig(body="humanoid", motion="cmu", num_envs=1, nthread=1, action_mode="reference")
    task = make_task(cfg)
    rise = task.clip_names.index("111_11")
    seated = torch.as_tensor(Motion.load(LIBRARY / "111_11.npz").qpos[:, 2] < 0.6)
    while not (int(task.clip[0]) == rise and seated[int(task.start[0]) : int(task.start[0]) + 10].all()):
        task.reset()  # reference state initialization picks clip and frame
    seat = task.model.geom("seat1").id
    data, touched = mujoco.MjData(task.model), set()
    for _ in range(8):  # holding the reference, the body settles onto the seat it hovered over
        task.step({task.agent: torch.zeros(1, task.act_dim)})
        s = task.sim.state()
        data.qpos[:], data.qvel[:] = s.qpos[0].numpy(), s.qvel[0].numpy()
        mujoco.mj_forward(task.model, data)
        touched |= set(_seat_contacts(task.model, data, seat))
    assert touched and touched <= set(SITTING_BODIES)


def test_seated_clips_need_level_ground():
    with pytest.raises(ConfigError, match="laid out on level ground only"):
        make_task(ImitationConfig(body="humanoid", motion="cmu", num_envs=1, nthread=1, terrain="rough"))


def test_add_seat_writes_the_seat_and_refuses_a_standing_clip(tmp_path, capsys):
    path = _unseated("111_11").save(tmp_path / "rise.npz")
    body = load_body("humanoid")
    assert main(["add-seat", str(path)]) == 0
    chair = infer_seat(_unseated("111_11"), body.model, forward_axis=body.info.forward_axis)
    assert Seat.of(Motion.load(path)) == chair and chair.back is not None
    assert main(["add-seat", str(path), "--no-backrest"]) == 0
    assert Seat.of(Motion.load(path)) == infer_seat(_unseated("111_11"), body.model)
    walk = Motion.load(LIBRARY / "02_02.npz").save(tmp_path / "walk.npz")
    before = hashlib.sha256(walk.read_bytes()).hexdigest()
    assert main(["add-seat", str(walk), "--out", str(tmp_path / "x.npz")]) == 2
    assert "does not start seated" in capsys.readouterr().err
    assert hashlib.sha256(walk.read_bytes()).hexdigest() == before and not (tmp_path / "x.npz").exists()
