"""The gait study's two recipes: observations, reward terms and the fall termination."""

import dataclasses
import math
from types import SimpleNamespace

import pytest
import torch

from biomimic.errors import ConfigError
from biomimic.tasks.recipes.gait import (
    THESIS_JOINTS,
    GaitConfig,
    GaitOptions,
    feet_crossed,
    quat_error,
    turned,
    velocity_goal,
)
from biomimic.tasks.registry import make_task
from biomimic.tasks.terms import root_frame


def _step(task, action):
    return task.step({task.agent: action})


def _task(recipe: str, **kw):
    return make_task(GaitConfig(recipe=recipe, num_envs=8, nthread=1, **kw))


def _gait(num_envs: int = 8, **options):
    return make_task(GaitConfig(num_envs=num_envs, nthread=1, gait=GaitOptions(**options)))


def _term(terms, name):
    return next(t for t in terms if t.name == name)


def _gait_qadr(task) -> torch.Tensor:
    names = task.entity.joint_names
    return torch.as_tensor(task.entity.joint_q[[names.index(n) for n in THESIS_JOINTS]])


@pytest.mark.parametrize("recipe", ["thesis", "gait-tracking"])
def test_recipes_step_and_report_their_terms(recipe):
    task = _task(recipe)
    obs = task.reset()[task.agent]
    assert obs.shape == (8, task.obs_dim) and torch.isfinite(obs).all()
    result = _step(task, torch.zeros(8, task.act_dim))
    reward = result.reward[task.agent]
    assert torch.isfinite(reward).all() and (reward >= 0).all() and (reward <= 1).all()
    assert "goal" in result.terms
    if recipe == "thesis":
        assert {"imitation", "feet_crossed"} <= set(result.terms)


def test_thesis_episodes_end_only_when_the_pelvis_falls():
    task = _task("thesis", site_deviation_threshold=1e-6)  # tracking thresholds do not apply
    task.reset()
    assert not _step(task, torch.zeros(8, task.act_dim)).terminated.any()  # at the reference start: far from a fall
    ended_early = torch.zeros(8, dtype=torch.bool)
    for _ in range(200):  # no muscle drive: the body collapses
        ended_early |= _step(task, -torch.ones(8, task.act_dim)).terminated
        if ended_early.all():
            break
    assert ended_early.all()
    s = task.sim.state()
    fall_height = _term(task.recipe.terminations, "fell").params["height"]
    assert fall_height == pytest.approx(0.86 * 0.93, abs=0.06)
    assert torch.isfinite(s.qpos).all()


def test_quat_error_small_angles():
    q_ref = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    a = 0.1
    q = torch.tensor([[math.cos(a / 2), 0.0, math.sin(a / 2), 0.0]])
    torch.testing.assert_close(quat_error(q, q_ref), torch.tensor([[0.0, a, 0.0]]))
    torch.testing.assert_close(quat_error(-q, q_ref), torch.tensor([[0.0, a, 0.0]]))  # same rotation


def test_on_the_reference_the_goal_is_met_and_feet_do_not_cross():
    """The reference walk itself, played back, earns the full velocity goal and never crosses
    its feet: both terms are read in the heading frame, whatever the body's forward axis. The
    terms are pure functions of a context, so the reference can stand in for the simulation."""
    task = _task("thesis")
    ref = task.ref.at(torch.arange(int(task.ref.lengths[0])))
    frame = root_frame(ref.root_quat, ref.site_pos, task.forward_axis)
    ctx = SimpleNamespace(state=ref, frame=frame, ref=ref)
    assert velocity_goal(ctx).mean() > 0.8  # not 1: the goal wants no sideways speed, and the pelvis sways
    assert not feet_crossed(ctx, **_term(task.recipe.factors, "feet_crossed").params).any()
    walking_sideways = ref.qvel.clone()
    walking_sideways[:, :2] = ref.qvel[:, :2].flip(1)  # swap world x and y: forward becomes sideways
    sideways = SimpleNamespace(state=dataclasses.replace(ref, qvel=walking_sideways), frame=frame, ref=ref)
    # the median: where the reference's pelvis almost stops (its forward speed dips to near 0
    # once a step), the swapped walk is not sideways either
    assert velocity_goal(sideways).median() < 0.01


def test_a_pelvis_turned_past_the_limit_ends_the_episode():
    """The reference never turns from itself; the same poses turned 40 degrees about the vertical
    have, past a 30-degree limit and not past a 50-degree one. With the option set, the recipe
    ends episodes on it."""
    task = _gait(2, max_heading_deg=30.0)
    assert "turned" in [t.name for t in task.recipe.terminations]
    ref = task.ref.at(torch.arange(int(task.ref.lengths[0])))
    half = math.radians(40.0) / 2
    yaw = torch.tensor([math.cos(half), 0.0, 0.0, math.sin(half)])
    w1, v1 = yaw[0], yaw[1:]
    w2, v2 = ref.root_quat[:, :1], ref.root_quat[:, 1:]
    rotated = torch.cat([w1 * w2 - (v2 @ v1)[:, None], w1 * v2 + w2 * v1 + torch.cross(v1.expand_as(v2), v2, dim=1)], 1)
    same = SimpleNamespace(state=ref, ref=ref)
    turned_state = SimpleNamespace(state=dataclasses.replace(ref, qpos=ref.qpos.clone()), ref=ref)
    turned_state.state.qpos[:, 3:7] = rotated
    assert not turned(same, math.radians(30.0)).any()
    assert turned(turned_state, math.radians(30.0)).all()
    assert not turned(turned_state, math.radians(50.0)).any()
    assert "turned" not in [t.name for t in _gait(2).recipe.terminations]


def test_effort_costs_the_mean_squared_activation():
    """Same starts, same excitations: the effort-weighted reward is lower by exactly
    weight x mean(act^2), and more so for a policy that excites every muscle fully."""
    plain, costly = _gait(), _gait(effort_weight=0.5)
    gaps = []
    for level in (-1.0, 1.0):  # excitation 0, then 1
        plain.reset(), costly.reset()
        action = torch.full((8, plain.act_dim), level)
        r_plain = _step(plain, action).reward[plain.agent]
        result = _step(costly, action)
        r_costly, info = result.reward[costly.agent], result
        act = costly.sim.state().act
        torch.testing.assert_close(r_plain - r_costly, 0.5 * act.square().mean(dim=1), atol=1e-6, rtol=0)
        gaps.append((r_plain - r_costly).mean().item())
        assert "effort" in info.terms
    assert gaps[1] > gaps[0] + 0.01


def test_bounce_costs_the_squared_vertical_pelvis_acceleration():
    """Same starts, same excitations: with the bounce cost the reward is lower by exactly
    weight x (vertical pelvis acceleration over the step / g)^2; limp muscles let the body sag,
    so the cost is not zero."""
    plain, costly = _gait(), _gait(bounce_weight=0.2)
    plain.reset(), costly.reset()
    before = costly.sim.state().qvel[:, 2].clone()  # the free root: world linear velocity first
    action = torch.full((8, plain.act_dim), -1.0)
    r_plain = _step(plain, action).reward[plain.agent]
    result = _step(costly, action)
    accel = (costly.sim.state().qvel[:, 2] - before) / costly.dt
    cost = 0.2 * (accel / 9.81).square()
    assert cost.min() > 1e-4
    torch.testing.assert_close(r_plain - result.reward[costly.agent], cost, atol=1e-5, rtol=1e-4)
    assert "bounce" in result.terms


def test_angle_term_scores_the_gait_joint_angles():
    """Same starts, same excitations: with the angle term the reward is (1 - goal - angle weight)
    x tracking + goal weight x goal + angle weight x exp(-k mean squared error of the eight gait
    angles); tracking and goal per environment come from runs with goal weight 0 and 0.2."""
    tasks = [_gait(**kw) for kw in ({"goal_weight": 0.0}, {}, {"angle_weight": 0.3, "angle_scale": 40.0})]
    rewards, infos = [], []
    for task in tasks:
        task.reset()
        result = _step(task, torch.zeros((8, task.act_dim)))
        rewards.append(result.reward[task.agent]), infos.append(result.terms)
    tracking = rewards[0]
    goal = (rewards[1] - 0.8 * tracking) / 0.2
    angled = tasks[2]
    ref = angled.ref.at(angled.start + angled.t, angled.clip)  # the frame the step was scored on
    qadr = _gait_qadr(angled)
    err = (angled.sim.state().qpos[:, qadr] - ref.qpos[:, qadr]).square().mean(1)
    assert err.min() > 0  # limp muscles: the angles have left the reference
    angles = torch.exp(-40.0 * err)
    torch.testing.assert_close(infos[2]["angles"], angles.mean(), atol=1e-5, rtol=0)  # logs means
    torch.testing.assert_close(rewards[2], 0.5 * tracking + 0.2 * goal + 0.3 * angles, atol=1e-5, rtol=0)
    assert "angles" not in infos[1]


def test_angle_joint_weights_scale_each_joints_squared_error():
    """A knee factor of 4 counts the knees' squared errors four times in the term's mean, the
    other angles once; a zero factor leaves that joint out."""
    rewards, errors = {}, {}
    for factors in ((1.0, 1.0, 4.0, 1.0), (0.0, 0.0, 1.0, 0.0)):
        task = _gait(4, angle_weight=0.3, angle_joint_weights=factors)
        task.reset()
        terms = _step(task, torch.zeros((4, task.act_dim))).terms
        ref = task.ref.at(task.start + task.t, task.clip)
        qadr = _gait_qadr(task)
        errors[factors] = (task.sim.state().qpos[:, qadr] - ref.qpos[:, qadr]).square()
        rewards[factors] = terms["angles"]
    sq = errors[(1.0, 1.0, 4.0, 1.0)]
    knees = [THESIS_JOINTS.index(f"knee_angle_{s}") for s in "rl"]
    factor = torch.ones(8)
    factor[knees] = 4.0
    expected = torch.exp(-40.0 * (sq * factor).mean(1)).mean()
    torch.testing.assert_close(rewards[(1.0, 1.0, 4.0, 1.0)], expected, atol=1e-5, rtol=0)
    knee_only = errors[(0.0, 0.0, 1.0, 0.0)][:, knees].sum(1) / 8
    torch.testing.assert_close(rewards[(0.0, 0.0, 1.0, 0.0)], torch.exp(-40.0 * knee_only).mean(), atol=1e-5, rtol=0)


@pytest.mark.parametrize("factors", [(1.0, 1.0, -1.0, 1.0), (1.0, 1.0, 4.0)])
def test_angle_joint_weights_must_be_four_non_negative_factors(factors):
    with pytest.raises(ConfigError, match="angle_joint_weights must be 4 factors >= 0"):
        _gait(2, angle_weight=0.3, angle_joint_weights=factors)


@pytest.mark.parametrize("goal, angle", [(0.8, 0.3), (-0.1, 0.0), (0.2, -0.5)])
def test_gait_weights_out_of_range_are_config_errors(goal, angle):
    with pytest.raises(ConfigError, match="angle_weight"):
        _gait(2, goal_weight=goal, angle_weight=angle)


@pytest.mark.parametrize(
    "options",
    [{"effort_weight": -0.1}, {"bounce_weight": -0.1}, {"angle_scale": 0.0}, {"max_heading_deg": -1.0}],
)
def test_negative_gait_weights_and_scales_are_config_errors(options):
    with pytest.raises(ConfigError, match="bounce_weight must be >= 0, angle_scale > 0 and max_heading_deg"):
        _gait(2, **options)
