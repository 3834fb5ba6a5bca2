"""The pipeline learns: a short CPU run tracks the walk clearly better than the untrained policy."""

import pytest
import torch

from biomimic.analysis.evaluate import evaluate
from biomimic.atomic import atomic_open
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig, Trainer
from biomimic.runs import load_checkpoint
from biomimic.tasks import ImitationConfig


@pytest.mark.slow
def test_short_run_beats_the_untrained_policy(tmp_path):
    cfg = TrainConfig(
        task=ImitationConfig(),
        runs_dir=str(tmp_path),
        run_name="learn",
        ppo=PPOConfig(total_steps=1_500_000),
        progress=False,
    )
    trainer = Trainer(cfg, tmp_path / "learn")
    with atomic_open(trainer.run_dir / "checkpoints" / "untrained.pt", "wb") as f:
        torch.save(trainer.checkpoint_state(), f)
    trainer.train()
    assert load_checkpoint(trainer.run_dir)["global_step"] >= 1_500_000
    before = evaluate(trainer.run_dir, num_envs=32, episode_steps=300, checkpoint="untrained.pt", progress=False)
    after = evaluate(trainer.run_dir, num_envs=32, episode_steps=300, progress=False)
    assert after["episode_length_mean"] > 1.5 * before["episode_length_mean"]
    assert after["frame_coverage"] > before["frame_coverage"] + 0.1
