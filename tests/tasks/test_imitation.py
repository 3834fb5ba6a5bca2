import numpy as np
import pytest
import torch

from biomimic.tasks import ImitationConfig, ImitationTask


@pytest.fixture(scope="module")
def task():
    return ImitationTask(ImitationConfig(num_envs=6, nthread=2, max_episode_steps=50, seed=1))


def test_observation_and_step_contract(task):
    obs = task.reset()
    assert obs.shape == (6, task.obs_dim) and torch.isfinite(obs).all()
    obs, reward, terminated, truncated, info = task.step(torch.zeros(6, task.act_dim))
    assert obs.shape == (6, task.obs_dim)
    assert reward.shape == terminated.shape == truncated.shape == (6,)
    assert ((reward >= 0) & (reward <= 1.11 + 1e-6)).all()
    assert set(info["metrics"]) >= {"joint_error_deg", "site_error_cm", "muscle_activation"}


def test_reference_state_init_matches_the_reference(task):
    """Just after a reset the body is in the reference state, so the first step tracks it well."""
    task.reset()
    s = task.sim.state()
    ref = task.ref.at(task.start)
    torch.testing.assert_close(s.qpos, ref.qpos, atol=1e-5, rtol=0)
    torch.testing.assert_close(s.site_pos, ref.site_pos, atol=1e-4, rtol=0)
    _, reward, terminated, _, info = task.step(torch.zeros(6, task.act_dim))
    assert not terminated.any()
    assert reward.mean() > 0.7
    assert info["metrics"]["site_error_cm"].max() < 3.0


def test_random_phases(task):
    starts = set()
    for _ in range(3):
        task.reset()
        starts |= set(task.start.tolist())
    assert len(starts) > 10


def test_terminates_when_the_body_leaves_the_reference(task):
    task.reset()
    s = task.sim.state()
    q, v = s.qpos.clone(), s.qvel.clone()
    q[2, 0] += 1.0  # pelvis a metre off the reference
    task.sim.reset(torch.tensor([2]), q[2:3], v[2:3])
    _, reward, terminated, _, info = task.step(torch.zeros(6, task.act_dim))
    assert terminated.tolist() == [False, False, True, False, False, False]
    assert info["episode_length"].tolist() == [1]
    assert task.t[2] == 0  # that environment was reset


def test_truncates_at_max_episode_steps():
    task = ImitationTask(
        ImitationConfig(
            num_envs=2, nthread=2, max_episode_steps=3, site_deviation_threshold=10.0, root_deviation_threshold=10.0
        )
    )
    task.reset()
    for _ in range(3):
        _, _, terminated, truncated, info = task.step(torch.zeros(2, task.act_dim))
    assert truncated.all() and not terminated.any()
    assert info["episode_success"].all()


def test_nan_in_simulation_resets_that_environment(task):
    task.reset()
    task.step(torch.zeros(6, task.act_dim))
    task.sim._qvel[4, 10] = np.nan  # what a diverging integration leaves behind
    obs, reward, terminated, _, info = task.step(torch.zeros(6, task.act_dim))
    assert info["unstable"] == 1
    assert terminated[4] and reward[4] == 0
    assert torch.isfinite(obs).all()
    obs, reward, terminated, _, info = task.step(torch.zeros(6, task.act_dim))
    assert info["unstable"] == 0 and torch.isfinite(reward).all()
