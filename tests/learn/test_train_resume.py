"""Runs write their folder, checkpoints are atomic, and a killed run resumes losing nothing."""

import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from biomimic.errors import CheckpointError
from biomimic.learn.train import load_run_config, resume, train
from biomimic.runs import load_checkpoint


def test_run_folder(tmp_path, tiny_config, metric_steps):
    run = train(tiny_config(tmp_path, "a"))
    assert (run / "config.json").is_file() and list((run / "tb").glob("events.out.tfevents.*"))
    assert metric_steps(run) == [64 * k for k in range(1, 9)]
    state = load_checkpoint(run)
    assert state["global_step"] == 512
    assert load_run_config(run).task.num_envs == 4
    with pytest.raises(CheckpointError, match="already holds a run"):
        train(tiny_config(tmp_path, "a"))


def test_resume_continues_with_everything_restored(tmp_path, tiny_config, metric_steps):
    run = train(tiny_config(tmp_path, "b", total=256))
    before = load_checkpoint(run)
    resume(run, total_steps=512)
    after = load_checkpoint(run)
    assert after["global_step"] == 512 and after["iteration"] == 8
    assert load_run_config(run).ppo.total_steps == 512  # the config says what it trained to
    assert metric_steps(run) == [64 * k for k in range(1, 9)]  # no duplicated or missing rows
    before, after = before["groups"]["legs22"]["ppo"], after["groups"]["legs22"]["ppo"]
    assert any(not torch.equal(before["agent"][k], after["agent"][k]) for k in before["agent"])
    assert "optimizer" in after and after["normalizer"]["count"] > before["normalizer"]["count"]


def test_corrupt_checkpoint_is_named(tmp_path, tiny_config):
    run = train(tiny_config(tmp_path, "c", total=128))
    (run / "checkpoints" / "latest.pt").write_bytes(b"\x00garbage")
    assert load_checkpoint(run)["global_step"] == 128  # the step file is still whole
    for path in (run / "checkpoints").glob("*.pt"):
        path.write_bytes(b"\x00garbage")
    with pytest.raises(CheckpointError, match="unreadable checkpoint"):
        resume(run)
    with pytest.raises(CheckpointError, match="not a run folder"):
        resume(tmp_path / "nothing")


def _newest_step_file(run) -> int:
    return max((int(p.stem.removeprefix("step_")) for p in (run / "checkpoints").glob("step_*.pt")), default=0)


def test_killed_run_resumes_from_last_checkpoint(tmp_path, metric_steps):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [
        sys.executable,
        "-m",
        "biomimic.cli",
        "train",
        "--runs-dir",
        str(tmp_path),
        "--run-name",
        "k",
        "--task.num-envs",
        "4",
        "--task.nthread",
        "2",
        "--ppo.total-steps",
        "100000",
        "--ppo.rollout-steps",
        "16",
        "--ppo.width",
        "32",
        "--ppo.blocks",
        "1",
        "--checkpoint-every",
        "1",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    run = tmp_path / "k"
    deadline = time.time() + 120
    # A checkpoint writes its step file, then latest.pt: once a step file past 192 exists, step
    # 192's save has finished both (waiting for step 192's own file raced the latest.pt write).
    while time.time() < deadline and _newest_step_file(run) <= 192:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    state = load_checkpoint(run)  # the last checkpoint written is intact
    done = state["global_step"]
    assert done >= 192
    resume(run, total_steps=done + 128)
    steps = metric_steps(run)
    assert steps == sorted(set(steps)) and steps[-1] == done + 128
    assert steps == [64 * k for k in range(1, len(steps) + 1)]


def test_resume_drops_a_torn_metrics_row(tmp_path, tiny_config, metric_steps):
    run = train(tiny_config(tmp_path, "t", total=256))
    with (run / "metrics.csv").open("a") as f:
        f.write("320,5,0.1")  # what a kill in the middle of a write leaves
    resume(run, total_steps=320)
    assert metric_steps(run) == [64 * k for k in range(1, 6)]
