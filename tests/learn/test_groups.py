"""Two agents in one world, each with its own policy group: per-agent observations and rewards
with shared episode ends, separate weights, a frozen group that acts but does not learn, and
checkpoints that hold every group by name."""

import numpy as np
import pytest
import torch

from biomimic.bodies.scene import build_scene
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig, Trainer
from biomimic.motion.library import load_motion
from biomimic.runs import load_checkpoint
from biomimic.sim import MujocoCPUSimulator
from biomimic.tasks.interface import Episodes, StepResult
from biomimic.tasks.observations import ObsLayout, concat


class TwoStanders:
    """Two legs22 bodies side by side, each an agent rewarded for keeping its pelvis up; an
    episode ends for both when either falls (real MuJoCo physics, a task of the smallest kind)."""

    def __init__(self, num_envs: int = 4):
        self.scene = build_scene({"left": "legs22", "right": "legs22"}, positions={"right": (0.0, 1.5, 0.0)})
        s = self.scene
        self.sim = MujocoCPUSimulator(s.model, num_envs, s.control_substeps, s.site_ids, nthread=1,
                                      foot_sensor_adr=s.foot_sensor_adr)  # fmt: skip
        self.agents, self.num_envs, self.device, self.dt = ("left", "right"), num_envs, self.sim.device, 0.01
        pose = load_motion("walk", "legs22").qpos[0]
        self.start = np.tile(s.model.qpos0, (num_envs, 1))
        self.start[:, s.entities["left"].qpos] = pose
        self.start[:, s.entities["right"].qpos] = pose + np.r_[0.0, 1.5, np.zeros(len(pose) - 2)]
        self.t = torch.zeros(num_envs, dtype=torch.long)
        self.returns = torch.zeros(num_envs)
        self.act_dims = {a: s.entities[a].num_actuators for a in self.agents}
        self._reset(torch.ones(num_envs, dtype=torch.bool))
        self.obs_layouts = {a: ObsLayout.of(self._terms(a)) for a in self.agents}

    def _terms(self, agent):
        index = self.scene.entities[agent]
        e = self.sim.state().entity(index)
        return [("root_height", e.root_height.unsqueeze(1)), ("joint_pos", e.qpos[:, index.joint_q])]

    def _reset(self, mask):
        qpos = torch.as_tensor(self.start, dtype=torch.float32)
        self.sim.reset(mask, qpos, torch.zeros(self.num_envs, self.scene.model.nv))
        self.t = torch.where(mask, 0, self.t)
        self.returns = torch.where(mask, 0.0, self.returns)

    def _observe(self):
        return {a: concat(self._terms(a)) for a in self.agents}

    def reset(self):
        self._reset(torch.ones(self.num_envs, dtype=torch.bool))
        return self._observe()

    def step(self, actions):
        ctrl = torch.zeros(self.num_envs, self.scene.model.nu)
        for agent, action in actions.items():
            ctrl[:, self.scene.entities[agent].actuators] = (0.5 + 0.5 * action).clamp(0, 1)
        unstable = self.sim.step(ctrl)
        self.t += 1
        s = self.sim.state()
        heights = {a: s.entity(self.scene.entities[a]).root_height for a in self.agents}
        reward = {a: torch.exp(-5 * (h - 0.9).abs()) for a, h in heights.items()}
        terminated = unstable | (heights["left"] < 0.6) | (heights["right"] < 0.6)
        truncated = ~terminated & (self.t >= 20)
        self.returns += reward["left"]
        done = terminated | truncated
        final = self._observe()
        episodes = Episodes(done, self.returns.clone(), self.t.clone(), truncated)
        self._reset(done)
        return StepResult(self._observe(), reward, terminated, truncated, final, episodes, {}, {}, unstable.sum())


@pytest.fixture(scope="module")
def two():
    return TwoStanders()


def test_a_step_gives_each_agent_its_own_observation_and_reward(two):
    obs = two.reset()
    assert set(obs) == {"left", "right"} and obs["left"].shape == (4, two.obs_layouts["left"].size)
    result = two.step({"left": torch.ones(4, 22), "right": -torch.ones(4, 22)})
    assert result.reward["left"].shape == result.reward["right"].shape == result.terminated.shape == (4,)
    assert not torch.equal(result.obs["left"], result.obs["right"])  # each its own body


def _cfg(tmp_path, frozen=()):
    return TrainConfig(ppo=PPOConfig(total_steps=4 * 8 * 4, rollout_steps=8, width=16, blocks=1),
                       runs_dir=str(tmp_path), run_name="pair", progress=False, frozen_agents=frozen)  # fmt: skip


def test_each_agent_trains_its_own_group_and_a_frozen_one_stays(two, tmp_path):
    trainer = Trainer(_cfg(tmp_path, frozen=("right",)), tmp_path / "pair", task=two)
    left, right = trainer.groups["left"].ppo, trainer.groups["right"].ppo
    assert left.agent is not right.agent
    before = {a: {k: v.clone() for k, v in g.ppo.agent.state_dict().items()} for a, g in trainer.groups.items()}
    trainer.train()
    after = {a: g.ppo.agent.state_dict() for a, g in trainer.groups.items()}
    assert any(not torch.equal(before["left"][k], after["left"][k]) for k in after["left"])
    assert all(torch.equal(before["right"][k], after["right"][k]) for k in after["right"])  # frozen
    state = load_checkpoint(tmp_path / "pair")
    assert set(state["groups"]) == {"left", "right"}
    assert ObsLayout.from_json(state["groups"]["right"]["obs_layout"]) == two.obs_layouts["right"]
    resumed = Trainer(_cfg(tmp_path, frozen=("right",)), tmp_path / "pair", resume_from=state, task=two)
    for agent in ("left", "right"):
        for k, v in resumed.groups[agent].ppo.agent.state_dict().items():
            assert torch.equal(v, after[agent][k])


def test_truncated_episodes_are_bootstrapped_from_their_last_observation(tmp_path, tiny_config):
    """Values come from one pass over the rollout after it; a truncated step's reward gains
    gamma x the value of the observation the episode ended in (not of the reset one)."""
    import dataclasses

    from biomimic.learn.train import Trainer
    from biomimic.tasks.registry import make_task

    cfg = tiny_config(tmp_path)
    cfg.ppo.normalize_obs = False  # the normalizer moves after the rollout; values are taken before
    cfg.task = dataclasses.replace(
        cfg.task, max_episode_steps=3, site_deviation_threshold=10.0, root_deviation_threshold=10.0
    )
    trainer = Trainer(cfg, tmp_path / "r")
    task = make_task(cfg.task)
    trainer.task = task
    seen = []
    step = task.step
    task.step = lambda actions: seen.append(step(actions)) or seen[-1]
    obs = task.reset()
    rollouts, _, _ = trainer._collect(obs, {"episodes": [], "unstable": 0, "metrics": {}})
    r, ppo, agent = rollouts[task.agent], trainer.groups[task.agent].ppo, task.agent
    torch.testing.assert_close(r.values, ppo.normalized_value(r.obs))
    for t, result in enumerate(seen):
        expected = result.reward[agent].clone()
        if result.truncated.any():
            final = ppo.normalize(result.final_obs[agent])
            assert not torch.equal(final, ppo.normalize(result.obs[agent]))
            expected += cfg.ppo.gamma * result.truncated * ppo.normalized_value(final)
        torch.testing.assert_close(r.rewards[t], expected)
    assert sum(bool(x.truncated.all()) for x in seen) == len(seen) // 3  # every third step
