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
from biomimic.motion.seat import PATCH_SPACING, SITTING_BODIES, Seat, infer_seat, lay_out, lowest_points
from biomimic.tasks import ImitationConfig, make_task

LIBRARY = Path(__file__).parents[2] / "src/biomimic/motion/data/humanoid_cmu"


def _unseated(name: str) -> Motion:
    m = Motion.load(LIBRARY / f"{name}.npz")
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


def test_the_inferred_seat_is_under_the_thighs_and_touches_nothing_else():
    motion = _unseated("111_11")
    body = load_body("humanoid")
    seat = infer_seat(motion, body.model)
    assert 0.3 < seat.height < 0.5  # a chair scaled to a 1.75 m person
    scene = load_body("humanoid", None, (("seat", seat.box()),))
    data, sid = mujoco.MjData(scene.model), scene.model.geom("seat").id
    sitting = np.flatnonzero(np.isin(scene.model.geom_bodyid, [scene.model.body(b).id for b in SITTING_BODIES]))
    lows, touched = [], set()
    for frame in range(motion.num_frames):
        data.qpos[:] = motion.qpos[frame]
        mujoco.mj_forward(scene.model, data)
        contacts = _seat_contacts(scene.model, data, sid)
        touched |= set(contacts)
        assert all(d > -1e-6 for d in contacts.values()), f"frame {frame} sinks into the seat: {contacts}"
        if motion.qpos[frame, 2] < 0.6:
            lows.append(lowest_points(scene.model, data, sitting).min())
    assert touched and touched <= set(SITTING_BODIES)
    assert min(lows) == pytest.approx(seat.height, abs=1e-6)  # the top meets the lowest seated point


def test_a_motion_that_does_not_start_seated_gets_no_seat():
    with pytest.raises(MotionFormatError, match="02_02: does not start seated"):
        infer_seat(Motion.load(LIBRARY / "02_02.npz"), load_body("humanoid").model)


@pytest.mark.parametrize(
    "meta,match",
    [
        ({"height": 0.4, "width": 0.4}, "must hold height"),
        ({"height": 0.4, "x": [0.3, 0.1], "width": 0.4}, "no volume"),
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
    (name, box), = boxes  # fmt: skip
    seat = Seat.of(rise)
    assert name == "seat1" and box.center[0] == pytest.approx(0.5 * (seat.x_min + seat.x_max) + PATCH_SPACING)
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
    assert main(["add-seat", str(path)]) == 0
    assert Seat.of(Motion.load(path)) == infer_seat(_unseated("111_11"), load_body("humanoid").model)
    walk = Motion.load(LIBRARY / "02_02.npz").save(tmp_path / "walk.npz")
    before = hashlib.sha256(walk.read_bytes()).hexdigest()
    assert main(["add-seat", str(walk), "--out", str(tmp_path / "x.npz")]) == 2
    assert "does not start seated" in capsys.readouterr().err
    assert hashlib.sha256(walk.read_bytes()).hexdigest() == before and not (tmp_path / "x.npz").exists()
