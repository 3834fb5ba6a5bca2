import numpy as np
import pytest
import torch

from biomimic.errors import ConfigError
from biomimic.learn.networks import ActorCritic
from biomimic.learn.normalizer import RunningNormalizer
from biomimic.learn.ppo import PPO, PPOConfig, Rollout


def test_gae_by_hand():
    ppo = PPO(2, 1, PPOConfig(gamma=0.9, gae_lambda=0.5))
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [1.0], [1.5]])
    dones = torch.tensor([[0.0], [1.0], [0.0]])
    r = Rollout(
        obs=torch.zeros(3, 1, 2),
        actions=torch.zeros(3, 1, 1),
        logprobs=torch.zeros(3, 1),
        values=values,
        rewards=rewards,
        dones=dones,
    )
    adv, ret = ppo.advantages(r, last_value=torch.tensor([2.0]))
    d2 = 3.0 + 0.9 * 2.0 - 1.5
    d1 = 2.0 - 1.0  # episode ended: no bootstrap
    d0 = 1.0 + 0.9 * 1.0 - 0.5
    expected = torch.tensor([[d0 + 0.45 * d1], [d1], [d2]])
    torch.testing.assert_close(adv, expected)
    torch.testing.assert_close(ret, expected + values)


def test_normalizer_matches_numpy():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(1000, 4)).astype(np.float32)
    norm = RunningNormalizer(4)
    for chunk in np.split(data, 10):
        norm.update(torch.from_numpy(chunk))
    np.testing.assert_allclose(norm.mean.numpy(), data.mean(0), rtol=1e-4)
    np.testing.assert_allclose(norm.var.numpy(), data.var(0), rtol=1e-3)
    out = norm(torch.from_numpy(data))
    assert abs(float(out.mean())) < 1e-3 and abs(float(out.std()) - 1) < 1e-2


def test_network_is_stochastic_and_deterministic_mode_is_the_mean():
    torch.manual_seed(0)
    net = ActorCritic(10, 3, width=32, blocks=2)
    obs = torch.randn(5, 10)
    dist = net.distribution(obs)
    torch.testing.assert_close(dist.mean, net.act_deterministic(obs))
    assert net.value(obs).shape == (5,)
    assert (dist.stddev - np.exp(-0.5)).abs().max() < 1e-6


def test_action_std_cap_bounds_the_noise_of_an_inherited_policy():
    """A fine-tune that caps the noise samples with at most the cap, whatever log_std it loads."""
    wide = ActorCritic(10, 3, width=32, blocks=2, init_log_std=-0.5)
    capped = ActorCritic(10, 3, width=32, blocks=2, init_log_std=-1.0, max_std=0.1)
    capped.load_state_dict(wide.state_dict())
    dist = capped.distribution(torch.randn(5, 10))
    torch.testing.assert_close(dist.stddev, torch.full((5, 3), 0.1))
    torch.testing.assert_close(capped.std(), torch.full((3,), 0.1))
    assert (wide.std() - np.exp(-0.5)).abs().max() < 1e-6


def test_a_negative_action_std_cap_is_a_config_error():
    with pytest.raises(ConfigError, match="max_action_std"):
        PPO(10, 3, PPOConfig(max_action_std=-0.1))


def _noise_samples(rho: float, steps: int, envs: int = 400, end_at: int = -1) -> torch.Tensor:
    """(steps, envs, 2) standardised exploration noise of `PPO.act` on a fixed observation."""
    torch.manual_seed(0)
    ppo = PPO(3, 2, PPOConfig(noise_correlation=rho, width=16, blocks=1, normalize_obs=False))
    obs = torch.randn(envs, 3)
    mean, std = ppo.agent.act_deterministic(obs), ppo.agent.std()
    out = []
    for t in range(steps):
        _, action, logp = ppo.act(obs)
        torch.testing.assert_close(logp, ppo.agent.distribution(obs).log_prob(action).sum(-1))
        out.append((action - mean) / std)
        if t == end_at:
            ppo.end_episodes(torch.ones(envs, dtype=torch.bool))
    return torch.stack(out)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9])
def test_correlated_noise_has_the_policy_std_and_the_asked_correlation(rho):
    eps = _noise_samples(rho, steps=60)
    assert abs(eps.std().item() - 1.0) < 0.03  # each step is still N(mean, std)
    lag1 = (eps[1:] * eps[:-1]).mean() / (eps[1:].std() * eps[:-1].std())
    assert abs(lag1.item() - rho) < 0.03


def test_an_ended_episode_starts_with_fresh_noise():
    eps = _noise_samples(0.9, steps=2, end_at=0)
    lag1 = (eps[1] * eps[0]).mean() / (eps[1].std() * eps[0].std())
    assert abs(lag1.item()) < 0.1


@pytest.mark.parametrize("rho", [-0.1, 1.0])
def test_noise_correlation_outside_0_1_is_a_config_error(rho):
    with pytest.raises(ConfigError, match="noise_correlation"):
        PPO(10, 3, PPOConfig(noise_correlation=rho))


def test_update_improves_a_bandit():
    """One-step task: reward is higher the closer the action is to +0.5; PPO should move there."""
    torch.manual_seed(0)
    ppo = PPO(
        1,
        1,
        PPOConfig(
            epochs=4, minibatches=2, lr_schedule="constant", learning_rate=3e-3, width=32, blocks=1, normalize_obs=False
        ),
    )
    obs = torch.ones(256, 1)
    for _ in range(30):
        nobs, action, logp = ppo.act(obs)
        value = ppo.normalized_value(nobs)
        reward = -(action - 0.5).square().squeeze(-1)
        r = Rollout(
            obs=obs[None],
            actions=action[None],
            logprobs=logp[None],
            values=value[None],
            rewards=reward[None],
            dones=torch.ones(1, 256),
        )
        ppo.update(r, torch.zeros(256))
    assert abs(float(ppo.act_deterministic(obs[:1])) - 0.5) < 0.15


def _one_large_update(cfg: PPOConfig) -> PPO:
    """A PPO after one update on a rollout whose advantages push the mean far (a large KL)."""
    torch.manual_seed(0)
    ppo = PPO(1, 1, cfg)
    obs = torch.ones(256, 1)
    nobs, action, logp = ppo.act(obs)
    rollout = Rollout(obs=obs[None], actions=action[None], logprobs=logp[None],
                      values=ppo.normalized_value(nobs)[None], rewards=100 * action.squeeze(-1)[None],
                      dones=torch.ones(1, 256))  # fmt: skip
    ppo.update(rollout, torch.zeros(256))
    return ppo


@pytest.mark.parametrize("floor", [1e-5, 1e-6])
def test_the_adaptive_learning_rate_stops_at_its_floor(floor):
    cfg = PPOConfig(learning_rate=1e-4, desired_kl=1e-9, epochs=8, minibatches=4, width=16, blocks=1,
                    init_log_std=-3.0, min_learning_rate=floor)  # fmt: skip
    assert _one_large_update(cfg).learning_rate == pytest.approx(max(floor, 1e-4 / 1.5**32))


def test_a_learning_rate_floor_of_zero_is_a_config_error():
    with pytest.raises(ConfigError, match="min_learning_rate"):
        PPO(10, 3, PPOConfig(min_learning_rate=0.0))
