"""The simulator factory's checks: a device the machine lacks is named before anything is built."""

import subprocess
import sys

import pytest
import torch

from biomimic.errors import ConfigError
from biomimic.sim.factory import check_device


def test_a_device_this_machine_lacks_is_a_clear_error():
    with pytest.raises(ConfigError, match="'cuda:99'.*(no CUDA GPU|CUDA GPU\\(s\\))"):
        check_device("cuda:99")
    with pytest.raises(ConfigError, match="unknown device 'gpu'"):
        check_device("gpu")
    check_device("cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="a machine with a GPU runs the GPU path instead")
def test_training_on_cuda_without_a_gpu_stops_with_the_reason(tmp_path):
    cli = [sys.executable, "-m", "biomimic.cli", "train", "--task.backend", "mujoco_warp", "--task.device", "cuda",
           "--runs-dir", str(tmp_path)]  # fmt: skip
    result = subprocess.run(cli, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "no CUDA GPU" in result.stderr and "Traceback" not in result.stderr
    assert not any(tmp_path.iterdir())  # no run folder for a run that never started
