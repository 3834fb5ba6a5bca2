"""`biomimic bench` on each simulator backend, at a size that says nothing about speed: every
figure is measured (raw, environment, training), finite, and its ratio is to the raw figure of
the same run."""

import math

import pytest

from biomimic.benchmark import BenchConfig, run_benchmark
from biomimic.sim.factory import BACKENDS


@pytest.mark.parametrize("backend", BACKENDS)
def test_bench_measures_raw_env_and_training_on_each_backend(backend):
    cfg = BenchConfig(bodies=("legs22",), batch_sizes=(2,), seconds=0.4, rounds=2, nthread=1, backend=backend)
    [row] = run_benchmark(cfg)
    assert row["body"] == "legs22" and row["num_envs"] == 2
    for key in ("raw_steps_per_s", "env_steps_per_s", "train_steps_per_s", "env_ratio", "train_ratio"):
        assert math.isfinite(row[key]) and row[key] > 0, (key, row)
    assert row["env_ratio"] < 2.0  # the environment is raw stepping plus work: it cannot be much faster
