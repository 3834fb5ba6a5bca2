"""Gait presets: both run, the rough one climbs its terrain curriculum and can start from a run."""

import pytest

from biomimic.errors import CheckpointError
from biomimic.learn.train import Trainer, resume, train
from biomimic.runs import load_checkpoint
from biomimic.studies.gait.presets import preset


def _small(cfg, tmp_path, name, steps):
    cfg.task.num_envs, cfg.task.nthread = 8, 1
    cfg.ppo.total_steps, cfg.ppo.rollout_steps = steps, 16
    cfg.runs_dir, cfg.run_name, cfg.progress, cfg.checkpoint_every = str(tmp_path), name, False, 1
    return cfg


def test_walk_rough_climbs_its_curriculum_from_a_level_run(tmp_path):
    level = train(_small(preset("walk-level"), tmp_path, "level", 8 * 16))
    cfg = _small(preset("walk-rough"), tmp_path, "rough", 3 * 8 * 16)
    cfg.init_from = str(level)
    trainer = Trainer(cfg, tmp_path / "rough")
    assert trainer.terrain_height == 0.02
    start = {k: v.clone() for k, v in trainer.ppo.agent.state_dict().items()}

    saved = load_checkpoint(level)["groups"]["legs22"]["ppo"]["agent"]
    assert saved.keys() == start.keys()
    assert all((saved[k] == v).all() for k, v in start.items())  # started from the level run
    trainer.train()
    assert trainer.terrain_height == 0.06  # the last stage
    assert trainer.task.body.model.hfield_size[0, 2] == pytest.approx(0.06)
    assert any((v != trainer.ppo.agent.state_dict()[k]).any() for k, v in start.items())  # it trained on
    resumed = Trainer(cfg, tmp_path / "rough", resume_from=load_checkpoint(tmp_path / "rough"))
    assert resumed.terrain_height == 0.06  # the stage follows the step counter on resume
    resume(tmp_path / "rough", total_steps=4 * 8 * 16)


def test_init_from_a_run_with_other_sizes_is_a_clear_error(tmp_path):
    level = train(_small(preset("walk-level"), tmp_path, "level", 8 * 16))
    cfg = _small(preset("walk-level", recipe="thesis"), tmp_path, "thesis", 8 * 16)
    cfg.init_from = str(level)
    with pytest.raises(CheckpointError, match="trained on inputs this task does not have"):
        Trainer(cfg, tmp_path / "thesis")


def test_walk_level_fine_tunes_a_plain_imitation_run_with_the_phase_as_new_inputs(tmp_path):
    """The tracking recipe appends the gait phase to the imitation observation: a policy trained
    without it starts the gait run acting exactly as before, whatever the phase says."""
    import torch

    from biomimic.learn.ppo import PPO
    from biomimic.learn.train import TrainConfig
    from biomimic.tasks.config import ImitationConfig

    plain = train(_small(TrainConfig(task=ImitationConfig(body="legs22")), tmp_path, "plain", 8 * 16))
    saved = load_checkpoint(plain)["groups"]["legs22"]
    before = PPO(saved["obs_dim"], saved["act_dim"], preset("walk-level").ppo)
    before.load_state_dict(saved["ppo"])
    cfg = _small(preset("walk-level"), tmp_path, "level", 8 * 16)
    cfg.init_from = str(plain)
    trainer = Trainer(cfg, tmp_path / "level")
    assert trainer.task.obs_dim == saved["obs_dim"] + 2
    obs = torch.randn(5, saved["obs_dim"])
    for phase in (torch.zeros(5, 2), torch.randn(5, 2)):
        widened = trainer.ppo.act_deterministic(torch.cat([obs, phase], dim=1))
        torch.testing.assert_close(widened, before.act_deterministic(obs))
        torch.testing.assert_close(trainer.ppo.value(torch.cat([obs, phase], dim=1)), before.value(obs))
    trainer.train()  # and it trains on


@pytest.mark.parametrize("name", ["walk-level", "walk-rough"])
def test_tracking_presets_weight_the_knee_and_correlate_the_noise_and_the_thesis_does_not(name):
    tracking, thesis = preset(name), preset(name, recipe="thesis")
    assert tracking.task.gait.angle_joint_weights[2] > 1 and tracking.ppo.noise_correlation > 0
    assert tracking.ppo.max_action_std > 0 and preset(name, from_scratch=True).ppo.max_action_std == 0
    assert thesis.task.gait.angle_weight == 0 and thesis.ppo.noise_correlation == 0
