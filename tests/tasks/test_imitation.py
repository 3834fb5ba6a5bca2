import numpy as np
import pytest
import torch

from biomimic.errors import ConfigError
from biomimic.tasks import ImitationConfig, make_task
from biomimic.tasks.interface import StepResult


@pytest.fixture(scope="module")
def task():
    return make_task(ImitationConfig(num_envs=6, nthread=2, max_episode_steps=50, seed=1))


def _step(task, action):
    return task.step({task.agent: action})


def test_observation_and_step_contract(task):
    assert task.agents == ("legs22",) and task.obs_layouts["legs22"].size == task.obs_dim
    obs = task.reset()
    assert obs["legs22"].shape == (6, task.obs_dim) and torch.isfinite(obs["legs22"]).all()
    result = _step(task, torch.zeros(6, task.act_dim))
    assert isinstance(result, StepResult) and result.obs["legs22"].shape == (6, task.obs_dim)
    reward = result.reward["legs22"]
    assert reward.shape == result.terminated.shape == result.truncated.shape == (6,)
    assert ((reward >= 0) & (reward <= 1.11 + 1e-6)).all()
    assert set(result.metrics) >= {"joint_error_deg", "site_error_cm", "muscle_activation"}
    assert result.unstable.dim() == 0 and all(v.dim() == 0 for v in result.terms.values())


def test_reference_state_init_matches_the_reference(task):
    """Just after a reset the body is in the reference state, so the first step tracks it well."""
    task.reset()
    s = task.sim.state()
    ref = task.ref.at(task.start)
    torch.testing.assert_close(s.qpos, ref.qpos, atol=1e-5, rtol=0)
    torch.testing.assert_close(s.site_pos, ref.site_pos, atol=1e-4, rtol=0)
    result = _step(task, torch.zeros(6, task.act_dim))
    assert not result.terminated.any()
    assert result.reward[task.agent].mean() > 0.7
    assert result.metrics["site_error_cm"].max() < 3.0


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
    task.sim.reset(torch.arange(6) == 2, q, v)
    result = _step(task, torch.zeros(6, task.act_dim))
    assert result.terminated.tolist() == [False, False, True, False, False, False]
    assert result.episodes.done.tolist() == result.terminated.tolist()
    assert result.episodes.ended()["lengths"].tolist() == [1]
    assert task.t[2] == 0  # that environment was reset


def test_truncates_at_max_episode_steps():
    task = make_task(
        ImitationConfig(
            num_envs=2, nthread=2, max_episode_steps=3, site_deviation_threshold=10.0, root_deviation_threshold=10.0
        )
    )
    task.reset()
    for _ in range(3):
        result = _step(task, torch.zeros(2, task.act_dim))
    assert result.truncated.all() and not result.terminated.any()
    assert result.episodes.done.all() and result.episodes.success.all()
    assert result.final_obs[task.agent].shape == (2, task.obs_dim)


def test_nan_in_simulation_resets_that_environment(task):
    task.reset()
    _step(task, torch.zeros(6, task.act_dim))
    task.sim._qvel[4, 10] = np.nan  # what a diverging integration leaves behind
    result = _step(task, torch.zeros(6, task.act_dim))
    assert result.unstable == 1
    assert result.terminated[4] and result.reward[task.agent][4] == 0
    assert torch.isfinite(result.obs[task.agent]).all()
    result = _step(task, torch.zeros(6, task.act_dim))
    assert result.unstable == 0 and torch.isfinite(result.reward[task.agent]).all()


def test_ground_variants_give_episodes_their_own_terrain_and_friction():
    from biomimic.errors import ConfigError

    cfg = ImitationConfig(num_envs=6, nthread=1, terrain="rough", ground_variants=3, friction_range=(0.5, 1.2))
    task = make_task(cfg)
    task.reset()
    batch = task.sim.batch
    models = [batch.get_model(i) for i in range(6)]
    mu = np.array([m.geom_friction[0, 0] for m in models])
    assert ((mu >= 0.5) & (mu <= 1.2)).all()
    assert len(set(mu.round(6))) == 3 and (mu[:3] == mu[3:]).all()  # env i on variant i % 3
    heights = [m.hfield_data.copy() for m in models]
    assert not np.array_equal(heights[0], heights[1]) and np.array_equal(heights[0], heights[3])
    assert (task.body.model.geom_friction[:, 0] == 1.0).all()  # the shared body model is untouched
    drawn = set()
    for _ in range(30):  # later episodes draw variants at random
        task._reset_where(torch.arange(6) == 0)
        drawn.add(round(float(batch.get_model(0).geom_friction[0, 0]), 6))
    assert drawn == set(mu.round(6))
    for _ in range(5):
        _step(task, torch.zeros(6, task.act_dim))
    assert torch.isfinite(task.sim.state().qpos).all()
    with pytest.raises(ConfigError, match="friction_range"):
        make_task(ImitationConfig(num_envs=2, nthread=1, friction_range=(1.0,)))


def test_slippery_ground_slides_the_feet_more():
    """Physics, not bookkeeping: a passive body dropped at the reference walking speed slides
    further over low-friction ground."""
    slide = []
    for mu in (0.05, 1.5):
        task = make_task(ImitationConfig(num_envs=4, nthread=1, friction_range=(mu, mu)))
        task.reset()
        x0 = task.sim.state().site_pos[:, 1:, 0].clone()  # the leg sites
        for _ in range(20):
            _step(task, torch.zeros(4, task.act_dim))
        moved = (task.sim.state().site_pos[:, 1:, 0] - x0).abs()
        slide.append(moved.min(dim=1).values.mean().item())  # the site that held on best: a stance foot
    assert slide[0] > slide[1] + 0.03


def test_follow_radius_pulls_the_reference_along_with_a_lagging_body():
    """A body that falls behind its reference sees it at most follow_radius away (observation,
    reward and the root termination alike); without the option the gap stays."""
    from types import SimpleNamespace

    for radius in (0.0, 0.2):
        task = make_task(ImitationConfig(num_envs=3, nthread=1, follow_radius=radius))
        task.reset()
        ref = task.ref.at(task.start + task.t, task.clip)
        lag = torch.tensor([[0.0, 0.0], [-0.1, 0.0], [-1.0, 0.5]])  # within the radius, and far behind
        sites = ref.site_pos.clone()
        sites[:, :, :2] += lag[:, None, :]
        followed = task._follow(SimpleNamespace(site_pos=sites), ref)
        gap = (sites[:, 0, :2] - followed.root_site_pos[:, :2]).norm(dim=1)
        if radius:
            torch.testing.assert_close(gap, torch.tensor([0.0, 0.1, 0.2]))
            shift = followed.root_site_pos - ref.root_site_pos
            torch.testing.assert_close(followed.qpos[:, :3] - ref.qpos[:, :3], shift)
            torch.testing.assert_close(followed.site_pos - ref.site_pos, shift[:, None, :].expand_as(ref.site_pos))
            assert (shift[:, 2] == 0).all() and (followed.rel_site_pos == ref.rel_site_pos).all()
            task._reset_where(torch.arange(3) == 2)
            assert (task.anchor[2] == 0).all() and (task.anchor[1] == 0).all()
        else:
            torch.testing.assert_close(gap, lag.norm(dim=1))
    from biomimic.errors import ConfigError

    with pytest.raises(ConfigError, match="follow_radius"):
        make_task(ImitationConfig(num_envs=2, nthread=1, follow_radius=-0.1))


def test_start_segments_send_episodes_where_they_fail():
    """With the walk's start frames in four parts, episodes that ended early from the third part
    make that part come up most; finished episodes update the part they started in."""
    task = make_task(ImitationConfig(num_envs=64, nthread=2, max_episode_steps=1, seed=0, start_segments=4))
    span = int(task._start_span(torch.zeros(1, dtype=torch.long)))
    for _ in range(60):
        task.sampler.update(torch.tensor([0, 1, 2, 3]), torch.tensor([False, False, True, False]))
    task.reset()
    part = task.start * 4 // span
    assert (task._start_segment(task.clip, task.start) == part).all()
    assert (part == 2).float().mean() > 0.7
    assert (part != 2).any()  # the solved parts still come up

    task.sampler.failure_rate[:] = 1.0
    started = task._start_segment(task.clip, task.start)
    _step(task, torch.zeros(64, task.act_dim))  # one-step episodes: all end unfailed
    tried = torch.zeros(4, dtype=torch.bool)
    tried[started] = True
    assert (task.sampler.failure_rate[tried] < 1.0).all() and (task.sampler.failure_rate[~tried] == 1.0).all()


def test_start_segments_must_be_positive():
    with pytest.raises(ConfigError, match="start_segments"):
        make_task(ImitationConfig(num_envs=2, start_segments=0))


def test_reset_at_given_start_frames(task):
    starts = torch.tensor([0, 50, 100, 150, 200, 250])
    task.reset(starts)
    assert (task.start == starts).all()
    torch.testing.assert_close(task.sim.state().qpos, task.ref.at(starts).qpos, atol=1e-5, rtol=0)
    with pytest.raises(ConfigError, match="starts"):
        task.reset(torch.tensor([0, 1]))
    with pytest.raises(ConfigError, match="starts"):
        task.reset(torch.full((6,), int(task.ref.lengths[0])))


def test_start_noise_makes_episodes_from_one_frame_differ():
    """`start_noise`: every independent hinge off its reference by about that std at the start,
    the root and coupled joints left as they are, a different draw per environment."""
    task = make_task(ImitationConfig(body="humanoid", num_envs=4, nthread=1, start_noise=0.05))
    task.reset(starts=torch.zeros(4, dtype=torch.long))
    offset = task.sim.state().qpos - task.ref.at(task.start, task.clip, ("qpos",)).qpos
    hinges = task.index.joint_q
    assert 0.03 < offset[:, hinges].std() < 0.07 and (offset[0, hinges] != offset[1, hinges]).all()
    others = torch.ones(offset.shape[1], dtype=torch.bool)
    others[hinges] = False
    assert offset[:, others].abs().max() < 1e-6
    with pytest.raises(ConfigError, match="start_noise"):
        make_task(ImitationConfig(num_envs=2, start_noise=-0.1))


def test_episodes_start_at_the_clip_and_frame_asked_for():
    task = make_task(ImitationConfig(body="humanoid", motion="cmu", num_envs=3, nthread=1))
    lengths = [int(n) for n in task.ref.lengths]
    task.reset(starts=torch.tensor([0, 5, lengths[2] - 1]), clips=torch.tensor([1, 0, 2]))
    assert task.clip.tolist() == [1, 0, 2] and task.start.tolist() == [0, 5, lengths[2] - 1]
    torch.testing.assert_close(task.sim.state().qpos[0], task.ref.at(task.start, task.clip, ("qpos",)).qpos[0])
    with pytest.raises(ConfigError, match="clips must be 3 indices in \\[0, 3\\)"):
        task.reset(starts=torch.zeros(3, dtype=torch.long), clips=torch.tensor([0, 1, 3]))
    with pytest.raises(ConfigError, match="frames within their clips"):
        task.reset(starts=torch.tensor([lengths[1], 0, 0]), clips=torch.tensor([1, 0, 0]))
