"""A scene of two bodies: each entity's root, joints, sites and foot forces read back as its own,
and its actions reach only its own actuators."""

import numpy as np
import pytest
import torch

from biomimic.bodies import load_body
from biomimic.bodies.scene import build_scene
from biomimic.errors import ConfigError
from biomimic.motion.kinematics import site_poses
from biomimic.motion.library import load_motion
from biomimic.sim import MujocoCPUSimulator


@pytest.fixture(scope="module")
def pair():
    scene = build_scene({"supporter": "legs22", "recipient": "legs22"}, positions={"recipient": (0.0, 1.5, 0.0)})
    sim = MujocoCPUSimulator(scene.model, 2, scene.control_substeps, scene.site_ids, nthread=1,
                             foot_sensor_adr=scene.foot_sensor_adr)  # fmt: skip
    return scene, sim


def _poses():
    walk = load_motion("walk", "legs22")
    a, b = walk.qpos[40].copy(), walk.qpos[90].copy()
    b[:2] = [0.3, 1.5]  # beside the first
    a[2] += 1.0  # the supporter held a metre up: its feet touch nothing
    return a, b


def test_each_entity_reads_back_its_own_state(pair):
    scene, sim = pair
    single = load_body("legs22")
    sup, rec = scene.entities["supporter"], scene.entities["recipient"]
    assert sup.joint_names == rec.joint_names == [single.model.joint(j).name for j in single.joints if j > 0]
    a, b = _poses()
    qpos = np.tile(scene.model.qpos0, (2, 1))
    qpos[:, sup.qpos], qpos[:, rec.qpos] = a, b
    sim.reset(torch.ones(2, dtype=torch.bool), torch.tensor(qpos, dtype=torch.float32), torch.zeros(2, scene.model.nv))
    s = sim.state()
    for index, pose in ((sup, a), (rec, b)):
        e = s.entity(index)
        torch.testing.assert_close(e.root_pos[0], torch.tensor(pose[:3], dtype=torch.float32))
        torch.testing.assert_close(e.root_quat[0], torch.tensor(pose[3:7], dtype=torch.float32))
        torch.testing.assert_close(e.qpos[0, index.joint_q], torch.tensor(pose[index.joint_q], dtype=torch.float32))
        expected_sites = site_poses(single.model, pose[None], single.mimic_site_ids)[0][0]
        torch.testing.assert_close(e.site_pos[0], torch.tensor(expected_sites, dtype=torch.float32), atol=1e-5, rtol=0)
    for _ in range(10):  # let the recipient settle onto the floor
        sim.step(torch.zeros(2, scene.model.nu))
    s = sim.state()
    assert (s.entity(sup).foot_force == 0).all()  # in the air
    assert (s.entity(rec).foot_force.sum(1) > 1.0).all()  # on the floor: its own sensors feel it


def test_actions_reach_only_their_entity(pair):
    scene, sim = pair
    sup, rec = scene.entities["supporter"], scene.entities["recipient"]
    a, b = _poses()
    qpos = np.tile(scene.model.qpos0, (2, 1))
    qpos[:, sup.qpos], qpos[:, rec.qpos] = a, b
    sim.reset(torch.ones(2, dtype=torch.bool), torch.tensor(qpos, dtype=torch.float32), torch.zeros(2, scene.model.nv))
    ctrl = torch.zeros(2, scene.model.nu)
    ctrl[:, sup.actuators] = 1.0  # full excitation of the supporter's muscles only
    assert sup.num_actuators == rec.num_actuators == 22
    for _ in range(3):
        sim.step(ctrl)
    s = sim.state()
    assert (s.entity(sup).act > 0.05).all() and (s.entity(rec).act == 0).all()
    assert (s.entity(rec).muscle_force.abs() < s.entity(sup).muscle_force.abs()).all()


def test_a_scene_has_the_bodys_physics_options_and_plain_entity_names():
    scene = build_scene({"one": "legs22"})
    single = load_body("legs22").model
    for option in ("timestep", "integrator", "iterations", "solver", "cone", "jacobian", "tolerance"):
        assert getattr(scene.model.opt, option) == getattr(single.opt, option)
    assert scene.model.nq == single.nq and scene.model.nu == single.nu
    with pytest.raises(ConfigError, match="plain words"):
        build_scene({"a/b": "legs22"})
