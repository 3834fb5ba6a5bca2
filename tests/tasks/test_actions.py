"""Actions as corrections to the reference ('reference' action mode): an action of 0 is the
reference's joint angle at the frame the step reaches (checked against MuJoCo's own joint names,
not the task's columns), +1 adds the configured share of the half range, for one body and for each
person of a pair; bodies without PD actuators and fine-tunes across modes are refused by name."""

import json

import numpy as np
import pytest
import torch

from biomimic.errors import ConfigError
from biomimic.learn.train import check_same_actions
from biomimic.tasks import ImitationConfig, make_task
from biomimic.tasks.recipes.assist import ROLES, AssistConfig


def _expected_targets(model, actuators, qpos_of_joint, ref_qpos):
    """Each actuator's reference angle, found through its joint's name, clipped to its range."""
    out = []
    for a in actuators:
        joint = model.joint(int(model.actuator_trnid[a, 0])).name
        low, high = model.actuator_ctrlrange[a]
        out.append(np.clip(ref_qpos[:, qpos_of_joint(joint)], low, high))
    return torch.as_tensor(np.stack(out, axis=1), dtype=torch.float32)


@pytest.mark.parametrize("action,share", [(0.0, 0.0), (1.0, 0.25)])
def test_reference_actions_add_to_the_references_next_angles(action, share):
    cfg = ImitationConfig(body="humanoid", num_envs=2, nthread=1, action_mode="reference", action_scale=0.5)
    task = make_task(cfg)
    task.reset(starts=torch.tensor([10, 20]))
    ahead = task.ref.at(task.start + 1, task.clip, ("qpos",)).qpos.numpy()
    task.step({task.agent: torch.full((2, task.act_dim), action)})
    m = task.model
    low, high = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    nudged = ahead.copy()
    for a in range(m.nu):  # +share of the span on each actuated column, before clipping
        nudged[:, m.jnt_qposadr[m.actuator_trnid[a, 0]]] += share * (high[a] - low[a])
    want = _expected_targets(m, range(m.nu), lambda j: m.jnt_qposadr[m.joint(j).id], nudged)
    torch.testing.assert_close(task.prev_action, want, atol=1e-5, rtol=0)


def test_each_person_of_a_pair_acts_around_their_own_reference():
    task = make_task(AssistConfig(num_envs=2, nthread=1, action_mode="reference"))
    task.reset(starts=torch.tensor([5, 40]))
    m = task.scene.model
    ahead = {r: task.roles[r].ref.at(task.start + 1, task.clip, ("qpos",)).qpos.numpy() for r in ROLES}
    task.step({r: torch.zeros(2, task.act_dims[r]) for r in ROLES})
    for r in ROLES:
        role = task.roles[r]
        scene_cols = role.qpos.tolist()  # the role's reference column k is scene qpos column scene_cols[k]
        want = _expected_targets(
            m, role.actuators.tolist(), lambda j, cols=scene_cols: cols.index(m.jnt_qposadr[m.joint(j).id]), ahead[r]
        )
        torch.testing.assert_close(role.prev_action, want, atol=1e-5, rtol=0)


def test_a_muscle_body_cannot_act_around_the_reference():
    with pytest.raises(ConfigError, match=r"legs22's actuator '.+' is not one \(use action_mode 'absolute'\)"):
        make_task(ImitationConfig(body="legs22", num_envs=1, nthread=1, action_mode="reference"))


@pytest.mark.parametrize("mode,scale", [("residual", 0.5), ("reference", 0.0), ("reference", 1.5)])
def test_unknown_modes_and_scales_are_named(mode, scale):
    with pytest.raises(ConfigError, match="action_mode|action_scale"):
        make_task(ImitationConfig(body="humanoid", num_envs=1, nthread=1, action_mode=mode, action_scale=scale))


def test_a_fine_tune_keeps_the_action_mode_of_its_start(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"task": {"body": "humanoid"}}))  # a run before the setting
    check_same_actions(tmp_path, ImitationConfig(body="humanoid"))
    with pytest.raises(ConfigError, match=r"action_mode 'absolute' .* this task with 'reference'"):
        check_same_actions(tmp_path, ImitationConfig(body="humanoid", action_mode="reference"))
    (tmp_path / "config.json").write_text(json.dumps({"task": {"action_mode": "reference", "action_scale": 0.3}}))
    with pytest.raises(ConfigError, match=r"--task.action-scale"):
        check_same_actions(tmp_path, ImitationConfig(body="humanoid", action_mode="reference", action_scale=0.5))
    check_same_actions(tmp_path, ImitationConfig(body="humanoid", action_mode="reference", action_scale=0.3))
