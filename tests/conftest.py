import os

# Offscreen rendering on the CPU, as `biomimic` sets it on import: a test module that imports
# mujoco before biomimic must not lose it.
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def legs22():
    from biomimic.bodies import load_body

    return load_body("legs22")


@pytest.fixture(scope="session")
def walk():
    from biomimic.motion.library import load_motion

    return load_motion("walk", "legs22")


def _tiny_config(tmp_path, name="r", total=512):
    """legs22 with 4 environments and 16-step rollouts: 64 steps an iteration, a checkpoint every
    second one, a few seconds of training for `total` steps."""
    from biomimic.learn.ppo import PPOConfig
    from biomimic.learn.train import TrainConfig
    from biomimic.tasks import ImitationConfig

    return TrainConfig(
        task=ImitationConfig(num_envs=4, nthread=2),
        runs_dir=str(tmp_path),
        run_name=name,
        ppo=PPOConfig(total_steps=total, rollout_steps=16, width=32, blocks=1),
        checkpoint_every=2,
        progress=False,
    )


def _metric_steps(run) -> list[int]:
    import csv

    with (run / "metrics.csv").open() as f:
        return [int(r["step"]) for r in csv.DictReader(f)]


@pytest.fixture(scope="session")  # a function, no state: module-scoped fixtures use it too
def tiny_config():
    """Make a TrainConfig of a run small enough to train in seconds."""
    return _tiny_config


@pytest.fixture
def metric_steps():
    """The steps of a run's metrics.csv rows, in file order."""
    return _metric_steps
