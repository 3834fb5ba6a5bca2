"""Reward and termination terms as pure functions of a step context, and how a recipe combines them."""

import math
from types import SimpleNamespace

import torch

from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.geometry import heading_rotation, quat_to_mat, rotation_angle
from biomimic.tasks.recipes.tracking import deviation_terminations, tracking_rewards
from biomimic.tasks.terms import DoneTerm, Recipe, RewardFactor, RewardTerm, mean_sq, mean_sq_norm

ERRORS = ("qpos", "qvel", "root_pos", "root_vel", "site_pos", "site_ori", "site_vel")


def _tracking(errors: dict) -> tuple[torch.Tensor, dict]:
    recipe = Recipe(observations=(), rewards=tuple(tracking_rewards(ImitationConfig())), terminations=())
    return recipe.reward(SimpleNamespace(errors=errors))


def test_errors_by_hand():
    a = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    b = torch.tensor([[1.0, 0.0], [3.0, 4.0]])
    torch.testing.assert_close(mean_sq(a, b), torch.tensor([2.0, 12.5]))
    p = torch.zeros(1, 2, 3)
    q = torch.tensor([[[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]]])
    torch.testing.assert_close(mean_sq_norm(p, q), torch.tensor([13.0]))


def test_perfect_tracking_earns_the_sum_of_weights():
    zero = {k: torch.zeros(3) for k in ERRORS}
    total, terms = _tracking(zero)
    torch.testing.assert_close(total, torch.full((3,), 1.11))
    assert set(terms) == set(ERRORS)
    errs = dict(zero, site_pos=torch.tensor([0.0, 0.01, 0.1]))
    total2, terms2 = _tracking(errs)
    expected = 1.11 - 0.6 + 0.6 * torch.exp(-40.0 * torch.tensor([0.0, 0.01, 0.1]))
    torch.testing.assert_close(total2, expected)
    assert total2[0] > total2[1] > total2[2]


def test_rotations():
    yaw = math.pi / 3
    q = torch.tensor([[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]])
    R = quat_to_mat(q)
    torch.testing.assert_close(R[0] @ torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.5, math.sqrt(3) / 2, 0.0]))
    H = heading_rotation(R, torch.tensor([1.0, 0.0, 0.0]))
    torch.testing.assert_close(
        H[0] @ R[0] @ torch.tensor([1.0, 0.0, 0.0]), torch.tensor([1.0, 0.0, 0.0]), atol=1e-6, rtol=0
    )
    torch.testing.assert_close(rotation_angle(R, torch.eye(3)[None]), torch.tensor([yaw]), atol=1e-4, rtol=0)


def test_a_recipe_sums_weighted_terms_and_applies_its_factors():
    """total = prod(factor where its condition holds) * sum(weight * term); a factor is logged
    as the share of environments it held in."""
    ctx = SimpleNamespace(x=torch.tensor([0.0, 1.0, 2.0]))
    recipe = Recipe(
        observations=(),
        rewards=(
            RewardTerm("a", lambda c: c.x, 0.5),
            RewardTerm("b", lambda c, k: torch.exp(-k * c.x), 2.0, {"k": 1.0}),
            RewardTerm("cost", lambda c: c.x.square(), -0.1),
        ),
        terminations=(),
        factors=(RewardFactor("big", lambda c: c.x > 1.5, 0.5),),
    )
    total, terms = recipe.reward(ctx)
    x = ctx.x
    expected = (0.5 * x + 2.0 * torch.exp(-x) - 0.1 * x.square()) * torch.tensor([1.0, 1.0, 0.5])
    torch.testing.assert_close(total, expected)
    assert terms["big"].tolist() == [0.0, 0.0, 1.0]


def test_terminations_are_any_of_their_terms():
    cfg = ImitationConfig(site_deviation_threshold=0.3, root_deviation_threshold=0.4)
    state = SimpleNamespace(qpos=torch.zeros(4, 1))
    site, root = torch.tensor([0.1, 0.31, 0.1, 0.5]), torch.tensor([0.1, 0.1, 0.41, 0.5])
    ctx = SimpleNamespace(state=state, site_deviation=site, root_deviation=root)
    recipe = Recipe(observations=(), rewards=(), terminations=tuple(deviation_terminations(cfg)))
    assert recipe.terminated(ctx).tolist() == [False, True, True, True]
    none = Recipe(observations=(), rewards=(), terminations=(DoneTerm("never", lambda c: c.site_deviation < 0),))
    assert not none.terminated(ctx).any()
