"""A policy widened for a new observation matches its old inputs by term name, wherever they sit."""

import pytest
import torch

from biomimic.errors import CheckpointError
from biomimic.learn.ppo import PPO, PPOConfig
from biomimic.learn.widen import widen_inputs
from biomimic.tasks.observations import ObsLayout, checkpoint_layout

OLD = ObsLayout((("joint_pos", 3), ("ref_site_pos", 4), ("prev_action", 2)))


def _trained(layout: ObsLayout) -> PPO:
    torch.manual_seed(0)
    ppo = PPO(layout.size, 2, PPOConfig(width=16, blocks=1))
    ppo.normalizer.update(3.0 + 2.0 * torch.randn(500, layout.size))  # not the identity
    return ppo


def _obs(layout: ObsLayout, values: dict[str, torch.Tensor]) -> torch.Tensor:
    return torch.cat([values[name] for name in layout.names], dim=1)


def _widened(old: PPO, new: ObsLayout) -> PPO:
    ppo = PPO(new.size, 2, PPOConfig(width=16, blocks=1))
    ppo.load_state_dict(widen_inputs(old.state_dict(), OLD, new))
    return ppo


@pytest.mark.parametrize(
    "new",
    [
        ObsLayout((("joint_pos", 3), ("partner_state", 5), ("ref_site_pos", 4), ("prev_action", 2))),  # inserted
        ObsLayout((("gait_phase", 2), ("prev_action", 2), ("joint_pos", 3), ("ref_site_pos", 4))),  # moved
    ],
    ids=["inserted", "moved"],
)
def test_widening_matches_columns_by_name(new):
    old = _trained(OLD)
    wide = _widened(old, new)
    values = {name: torch.randn(6, size) for name, size in new.terms}
    x_old, x_new = _obs(OLD, values), _obs(new, values)
    torch.testing.assert_close(wide.act_deterministic(x_new), old.act_deterministic(x_old))
    torch.testing.assert_close(wide.value(x_new), old.value(x_old))
    for name in set(new.names) - set(OLD.names):  # the new inputs have no say yet
        values[name] = 100 * torch.randn_like(values[name])
    torch.testing.assert_close(wide.act_deterministic(_obs(new, values)), old.act_deterministic(x_old))


def test_a_renamed_or_resized_term_is_named_not_reused():
    old = _trained(OLD)
    renamed = ObsLayout((("joint_pos", 3), ("ref_sites", 4), ("prev_action", 2)))
    with pytest.raises(CheckpointError, match="trained on inputs this task does not have: ref_site_pos"):
        widen_inputs(old.state_dict(), OLD, renamed)
    resized = ObsLayout((("joint_pos", 3), ("ref_site_pos", 6), ("prev_action", 2)))
    with pytest.raises(CheckpointError, match=r"ref_site_pos \(4 -> 6\)"):
        widen_inputs(old.state_dict(), OLD, resized)


def test_checkpoints_without_a_layout_read_as_the_leading_terms():
    task = ObsLayout((*OLD.terms, ("gait_phase", 2)))
    assert checkpoint_layout({"obs_dim": OLD.size}, task) == OLD
    assert checkpoint_layout({"obs_dim": 9, "obs_layout": OLD.to_json()}, task) == OLD
    with pytest.raises(CheckpointError, match="do not start with that many"):
        checkpoint_layout({"obs_dim": 5}, task)
