"""PPO with GAE, in the spirit of CleanRL: one readable loop over a batched torch environment."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch

from biomimic.errors import ConfigError
from biomimic.learn.distributed import World, average_gradients, broadcast_state, mean
from biomimic.learn.networks import ActorCritic
from biomimic.learn.normalizer import RunningNormalizer


@dataclass
class PPOConfig:
    total_steps: int = 6_000_000
    """Environment steps (summed over environments) to train for."""
    rollout_steps: int = 32
    """Steps per environment between updates (MuscleMimic's public config: 20)."""
    epochs: int = 2
    minibatches: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    value_clip: float = 0.2
    value_coef: float = 1.0
    entropy_coef: float = 0.0
    max_grad_norm: float = 1.0
    learning_rate: float = 3e-4
    lr_schedule: Literal["constant", "linear", "adaptive"] = "adaptive"
    """'adaptive' scales the learning rate to keep the policy KL near `desired_kl` (as rsl_rl)."""
    desired_kl: float = 0.01
    min_learning_rate: float = 1e-5
    """The adaptive schedule's floor (rsl_rl's). A policy of many actions with a small std can pass
    the KL target even at 1e-5, and then goes on moving at the floor's pace; a lower floor lets
    the schedule hold the target."""
    width: int = 256
    blocks: int = 2
    init_log_std: float = -1.0
    max_action_std: float = 0.0
    """Cap on the policy's action standard deviation (0: none). Muscle excitations live in [0, 1]:
    a fine-tune can bound the exploration noise it inherits (the gait policies' had grown to
    0.31), so that it refines the movements that need fine control rather than ones that
    survive their own noise."""
    noise_correlation: float = 0.0
    """Correlation of the exploration noise from one control step to the next, in [0, 1): the
    noise follows eps_t = rho eps_(t-1) + sqrt(1 - rho^2) xi_t, so each step's action is still
    drawn from N(mean, std) (the log-probabilities PPO uses are unchanged) but a push lasts about
    1 / (1 - rho) steps. 0: white noise. Muscle activation filters white noise at 100 Hz to
    little, so a policy whose gait needs a coordinated change over a tenth of a second (a stance
    knee that yields at heel strike) hardly tries it."""
    normalize_obs: bool = True
    symmetry_coef: float = 0.0
    """Weight of the mirror-symmetry loss |mu(s) - M_a mu(M_s s)|^2 on the policy mean (needs a
    bilateral walking body; see tasks/symmetry.py). 0: off."""


@dataclass
class Rollout:
    obs: torch.Tensor  # (T, N, obs) normalized
    actions: torch.Tensor
    logprobs: torch.Tensor
    values: torch.Tensor
    rewards: torch.Tensor
    dones: torch.Tensor  # episode ended after this step (terminated or truncated)


class PPO:
    def __init__(self, obs_dim: int, act_dim: int, cfg: PPOConfig, device: torch.device | str = "cpu"):
        if cfg.max_action_std < 0:
            raise ConfigError(f"max_action_std must be >= 0 (0: no cap), got {cfg.max_action_std}")
        if not 0 <= cfg.noise_correlation < 1:
            raise ConfigError(f"noise_correlation must be in [0, 1), got {cfg.noise_correlation}")
        if cfg.min_learning_rate <= 0:
            raise ConfigError(f"min_learning_rate must be > 0, got {cfg.min_learning_rate}")
        self.cfg = cfg
        self.agent = ActorCritic(obs_dim, act_dim, cfg.width, cfg.blocks, cfg.init_log_std, cfg.max_action_std)
        self.agent.to(device)
        self.normalizer = RunningNormalizer(obs_dim).to(device)
        self.optimizer = torch.optim.Adam(self.agent.parameters(), lr=cfg.learning_rate, eps=1e-5)
        self.learning_rate = cfg.learning_rate
        self.mirrors = None  # (observation mirror, action mirror), set for the symmetry loss
        self.noise = None  # (N, act_dim) standard-normal exploration noise, kept when correlated
        self.world = World()  # the ranks this learner's gradients are averaged over (learn/distributed.py)

    def join(self, world: World) -> None:
        """Train data-parallel over `world`: rank 0's parameters and normalizer on every rank now,
        gradients, KL and normalizer statistics averaged from here on."""
        self.world = world
        broadcast_state(self.agent, world)
        broadcast_state(self.normalizer, world)

    def set_mirrors(self, obs_mirror, act_mirror) -> None:
        self.mirrors = (obs_mirror, act_mirror)

    def symmetry_loss(self, nobs: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        """Mean squared gap between the policy's mean action and the mirror of its mean action on
        the mirrored observation (mirrored as raw observations, then normalized)."""
        obs_m, act_m = self.mirrors
        raw = self.normalizer.inverse(nobs) if self.cfg.normalize_obs else nobs
        mirrored_mean = self.agent.actor(self.normalize(obs_m(raw)))
        return (mean - act_m(mirrored_mean)).square().mean()

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        return self.normalizer(obs) if self.cfg.normalize_obs else obs

    @torch.inference_mode()
    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(normalized observation, action, its log-probability). Values are left to
        `normalized_value` over the whole rollout at once: one large batch instead of a small
        one per step (the critic is half the network)."""
        nobs = self.normalize(obs)
        dist = self.agent.distribution(nobs)
        rho = self.cfg.noise_correlation
        fresh = torch.randn_like(dist.mean)
        if rho > 0 and self.noise is not None and self.noise.shape == fresh.shape:
            fresh = rho * self.noise + (1 - rho**2) ** 0.5 * fresh
        self.noise = fresh if rho > 0 else None
        action = dist.mean + dist.stddev * fresh
        return nobs, action, dist.log_prob(action).sum(-1)

    @torch.inference_mode()
    def end_episodes(self, done: torch.Tensor) -> None:
        """Environments whose episode ended start the next one with fresh noise (correlated
        noise would carry the last episode's push into the new start)."""
        if self.noise is not None:
            self.noise = torch.where(done.unsqueeze(1), torch.randn_like(self.noise), self.noise)

    @torch.inference_mode()
    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.agent.value(self.normalize(obs))

    @torch.inference_mode()
    def normalized_value(self, nobs: torch.Tensor) -> torch.Tensor:
        """Values of observations already normalized (leading dims kept)."""
        return self.agent.value(nobs.flatten(0, -2)).reshape(nobs.shape[:-1])

    @torch.inference_mode()
    def act_deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        return self.agent.act_deterministic(self.normalize(obs))

    @torch.no_grad()
    def advantages(self, r: Rollout, last_value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        cfg = self.cfg
        adv = torch.zeros_like(r.rewards)
        gae = torch.zeros_like(last_value)
        for t in reversed(range(r.rewards.shape[0])):
            next_value = last_value if t == r.rewards.shape[0] - 1 else r.values[t + 1]
            not_done = 1.0 - r.dones[t]
            delta = r.rewards[t] + cfg.gamma * next_value * not_done - r.values[t]
            gae = delta + cfg.gamma * cfg.gae_lambda * not_done * gae
            adv[t] = gae
        return adv, adv + r.values

    def set_progress(self, fraction: float) -> None:
        if self.cfg.lr_schedule == "linear":
            self.learning_rate = self.cfg.learning_rate * max(0.0, 1.0 - fraction)
            for group in self.optimizer.param_groups:
                group["lr"] = self.learning_rate

    def update(self, r: Rollout, last_value: torch.Tensor) -> dict[str, float]:
        cfg = self.cfg
        adv, returns = self.advantages(r, last_value)
        obs, actions = r.obs.flatten(0, 1), r.actions.flatten(0, 1)
        old_logp, old_values = r.logprobs.flatten(), r.values.flatten()
        adv, returns = adv.flatten(), returns.flatten()
        batch = obs.shape[0]
        mb_size = batch // cfg.minibatches
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clip_fraction": 0.0}
        updates = 0
        for _ in range(cfg.epochs):
            perm = torch.randperm(batch, device=obs.device)
            for start in range(0, mb_size * cfg.minibatches, mb_size):
                idx = perm[start : start + mb_size]
                dist = self.agent.distribution(obs[idx])
                logp = dist.log_prob(actions[idx]).sum(-1)
                log_ratio = logp - old_logp[idx]
                ratio = log_ratio.exp()
                mb_adv = adv[idx]
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                policy_loss = torch.max(-mb_adv * ratio, -mb_adv * ratio.clamp(1 - cfg.clip, 1 + cfg.clip)).mean()
                value = self.agent.value(obs[idx])
                value_clipped = old_values[idx] + (value - old_values[idx]).clamp(-cfg.value_clip, cfg.value_clip)
                value_loss = (
                    0.5 * torch.max((value - returns[idx]).square(), (value_clipped - returns[idx]).square()).mean()
                )
                entropy = dist.entropy().sum(-1).mean()
                loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
                if cfg.symmetry_coef > 0 and self.mirrors is not None:
                    symmetry = self.symmetry_loss(obs[idx], dist.mean)
                    loss = loss + cfg.symmetry_coef * symmetry
                    stats["symmetry_loss"] = stats.get("symmetry_loss", 0.0) + symmetry.item()
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                average_gradients(self.agent, self.world)
                torch.nn.utils.clip_grad_norm_(self.agent.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - log_ratio).mean().item()
                    stats["policy_loss"] += policy_loss.item()
                    stats["value_loss"] += value_loss.item()
                    stats["entropy"] += entropy.item()
                    stats["approx_kl"] += approx_kl
                    stats["clip_fraction"] += ((ratio - 1).abs() > cfg.clip).float().mean().item()
                updates += 1
                if cfg.lr_schedule == "adaptive":
                    approx_kl = mean(approx_kl, self.world)  # every rank adapts alike
                    if approx_kl > 2.0 * cfg.desired_kl:
                        self.learning_rate = max(cfg.min_learning_rate, self.learning_rate / 1.5)
                    elif 0.0 < approx_kl < cfg.desired_kl / 2.0:
                        self.learning_rate = min(1e-2, self.learning_rate * 1.5)
                    for group in self.optimizer.param_groups:
                        group["lr"] = self.learning_rate
        out = {k: v / max(1, updates) for k, v in stats.items()}
        out["learning_rate"] = self.learning_rate
        out["action_std"] = self.agent.std().mean().item()
        return out

    def state_dict(self) -> dict:
        return {
            "agent": self.agent.state_dict(),
            "normalizer": self.normalizer.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "learning_rate": self.learning_rate,
        }

    def load_state_dict(self, state: dict) -> None:
        self.agent.load_state_dict(state["agent"])
        self.normalizer.load_state_dict(state["normalizer"])
        if "optimizer" in state:
            self.optimizer.load_state_dict(state["optimizer"])
        self.learning_rate = state.get("learning_rate", self.learning_rate)
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate
