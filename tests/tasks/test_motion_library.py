"""The imitation task on a motion library: several clips, adaptive sampling by failure rate."""

import numpy as np
import torch

from biomimic.motion.dataset import DatasetConfig, retarget_dataset
from biomimic.motion.synthetic import write_clips
from biomimic.runs import load_checkpoint
from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.registry import make_task
from biomimic.tasks.sampling import ClipSampler


def test_sampler_favours_clips_that_fail():
    sampler = ClipSampler(3, "adaptive", generator=torch.Generator().manual_seed(0))
    for _ in range(50):
        sampler.update(torch.tensor([0, 1, 2, 2]), torch.tensor([False, True, True, False]))
    p = sampler.probabilities()
    assert p[1] > p[2] > p[0]
    assert p[0] > 0  # solved clips still come up
    counts = torch.bincount(sampler.sample(5000), minlength=3).float() / 5000
    np.testing.assert_allclose(counts.numpy(), p.numpy(), atol=0.03)
    uniform = ClipSampler(3, "uniform")
    uniform.update(torch.tensor([1]), torch.tensor([True]))
    np.testing.assert_allclose(uniform.probabilities().numpy(), 1 / 3)


def test_imitation_task_trains_on_a_motion_library(tmp_path):
    from biomimic.learn.ppo import PPOConfig
    from biomimic.learn.train import TrainConfig, Trainer, train

    write_clips(tmp_path / "src", "legs22", 4, seconds=1.5, fps=100.0)
    retarget_dataset(tmp_path / "src", tmp_path / "lib", DatasetConfig(workers=1, test_fraction=0.0), progress=False)
    cfg = ImitationConfig(motion=str(tmp_path / "lib"), num_envs=16, nthread=1)
    task = make_task(cfg)
    assert task.ref.num_clips == 4 and not task.ref.cyclic
    assert len(set(task.clip.tolist())) > 1  # episodes start on different clips
    # Each environment's reference is its own clip's: the root starts where that clip is.
    frame = task.ref.at(task.start, task.clip)
    np.testing.assert_allclose(task.sim.state().qpos[:, :3].numpy(), frame.qpos[:, :3].numpy(), atol=1e-5)
    before = task.sampler.failure_rate.clone()
    for _ in range(60):
        task.step({task.agent: torch.zeros(task.num_envs, task.act_dim)})  # no muscle drive: episodes fail early
    assert (task.sampler.failure_rate != before).any()
    # A short PPO run on the library: trains, logs, checkpoints.
    tc = TrainConfig(
        task=cfg, ppo=PPOConfig(total_steps=16 * 32 * 2, rollout_steps=32), runs_dir=str(tmp_path), run_name="run"
    )
    run = train(tc)
    rows = (run / "metrics.csv").read_text().splitlines()
    assert len(rows) == 3 and (run / "checkpoints" / "latest.pt").is_file()
    trainer = Trainer(tc, run, resume_from=load_checkpoint(run))
    assert trainer.task.ref.num_clips == 4


def test_mean_root_height_covers_every_clip():
    """The standing height fall thresholds use averages every clip's frames, not clip 0's."""
    import torch

    from biomimic.bodies import load_body
    from biomimic.motion.library import load_motion
    from biomimic.tasks.reference import ReferenceTrajectory

    body = load_body("legs22")
    walk = load_motion("walk", "legs22")
    low = load_motion("walk", "legs22")
    low.qpos = low.qpos.copy()
    low.qpos[:, 2] -= 0.1
    cpu, rel = torch.device("cpu"), lambda q, p: p - p[:, :1]
    ref = ReferenceTrajectory([walk, low], body.model, body.mimic_site_ids, 0.01, cpu, rel)
    one = ReferenceTrajectory([walk], body.model, body.mimic_site_ids, 0.01, cpu, rel)
    n0, n1 = (int(n) for n in ref.lengths)
    expected = (n0 * one.mean_root_height() + n1 * (one.mean_root_height() - 0.1)) / (n0 + n1)
    assert abs(ref.mean_root_height() - expected) < 1e-4
