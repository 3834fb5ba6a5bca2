"""The PD humanoid end to end: a tracking run on one role of the help-up pair, then its video."""

import imageio.v3 as iio
import torch

from biomimic.analysis.render import render
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig, train
from biomimic.motion.help_up import RECIPIENT, help_up_pair
from biomimic.tasks import ImitationConfig, make_task


def test_the_humanoid_tracks_trains_and_renders(tmp_path):
    pair, _ = help_up_pair()
    rise = pair.motions["recipient"].save(tmp_path / "rise.npz")
    task = make_task(ImitationConfig(body=RECIPIENT, motion=str(rise), num_envs=4, nthread=2))
    assert task.dt == 1 / 30 and task.act_dim == 69
    task.reset()
    # Action 0 asks every joint for the middle of its range: PD targets, not excitations.
    result = task.step({task.agent: torch.zeros(4, 69)})
    middle = torch.as_tensor(task.body.model.actuator_ctrlrange.mean(axis=1), dtype=torch.float32)
    torch.testing.assert_close(task.actions.controls(torch.zeros(4, 69)), middle.expand(4, -1))
    assert torch.isfinite(result.reward[task.agent]).all()
    cfg = TrainConfig(
        task=ImitationConfig(body=RECIPIENT, motion=str(rise), num_envs=4, nthread=2),
        runs_dir=str(tmp_path / "runs"),
        run_name="humanoid",
        ppo=PPOConfig(total_steps=128, rollout_steps=16, width=32, blocks=1),
        progress=False,
    )
    run = train(cfg)
    out = render(run, tmp_path / "h.mp4", seconds=0.3, width=160, height=120, progress=False)
    frames = list(iio.imiter(out))
    assert len(frames) == 9  # 0.3 s at the humanoid's 30 Hz control rate
    assert frames[0].shape == (120, 160, 3) and frames[0].std() > 5
