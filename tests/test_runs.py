"""The run folder: crafted checkpoints run no code, one writer at a time, and a run killed at any
of its write points resumes with no duplicated metrics and no temporary files left."""

import errno
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
import torch

from biomimic import runs
from biomimic.cli import main
from biomimic.errors import CheckpointError
from biomimic.learn.train import resume, train


class _Payload:
    """Unpickling this runs a shell command: what a crafted checkpoint would carry."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _crafted_run(tmp_path):
    run = tmp_path / "crafted"
    shutil.copytree(runs.shipped_policy("legs22-walk"), run)
    marker = tmp_path / "code-ran"
    torch.save({"ppo": _Payload(marker), "global_step": 1}, run / "checkpoints" / "latest.pt")
    return run, marker


ENTRY_POINTS = {
    "eval": lambda run, tmp: ["eval", str(run), "--num-envs", "2", "--episode-steps", "5"],
    "render": lambda run, tmp: ["render", str(run), "--seconds", "0.1", "--out", str(tmp / "v.mp4")],
    "resume": lambda run, tmp: ["train", "--resume", str(run)],
    "init-from": lambda run, tmp: ["train", "--init-from", str(run), "--runs-dir", str(tmp), "--task.num-envs", "2"],
    "export-policy": lambda run, tmp: ["export-policy", str(run), str(tmp / "exported")],
    "gait": lambda run, tmp: ["gait", str(run), "--terrain", "level", "--episodes", "1", "--seconds", "0.1"],
    "demo": lambda run, tmp: ["demo", "--level-policy", str(run), "--out", str(tmp / "demo"), "--episodes", "1"],
}


@pytest.mark.parametrize("entry", ENTRY_POINTS)
def test_a_crafted_checkpoint_runs_no_code(entry, tmp_path, capsys):
    run, marker = _crafted_run(tmp_path)
    assert main(ENTRY_POINTS[entry](run, tmp_path)) == 2
    assert not marker.exists()
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "refused" in errors[0], errors


def test_a_damaged_checkpoint_is_not_called_crafted(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "latest.pt").write_bytes(b"\x00garbage")
    with pytest.raises(CheckpointError, match="not a checkpoint file, or a damaged one"):
        runs.load_checkpoint(tmp_path)


def test_checkpoints_of_earlier_versions_still_load():
    for name in runs.shipped_policies():  # written with numpy's random state as an array
        state = runs.load_checkpoint(runs.shipped_policy(name))
        runs.restore_rng_state(state["rng"])
        assert state["global_step"] > 0


def test_random_state_round_trips_through_a_checkpoint(tmp_path):
    import random

    import numpy as np

    path = tmp_path / "s.pt"
    torch.save({"ppo": {}, "global_step": 0, "rng": runs.rng_state()}, path)
    expected = (torch.rand(3), np.random.rand(3), random.random())
    runs.restore_rng_state(runs.safe_load(path)["rng"])
    got = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(expected[0], got[0]) and (expected[1] == got[1]).all() and expected[2] == got[2]


def test_a_second_writer_is_refused(tmp_path, tiny_config):
    cfg = tiny_config(tmp_path, total=128)
    run = tmp_path / "r"
    with runs.RunLock(run):  # another process training this run
        with pytest.raises(CheckpointError, match="being written by another process"):
            train(cfg)
    train(cfg)
    with runs.RunLock(run):
        with pytest.raises(CheckpointError, match="being written by another process"):
            resume(run, total_steps=256)
    assert runs.load_checkpoint(run)["global_step"] == 128


def test_a_full_disk_keeps_the_last_checkpoint_and_no_temp_file(tmp_path, monkeypatch, tiny_config, metric_steps):
    run = train(tiny_config(tmp_path, total=128))

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(OSError):
        resume(run, total_steps=256)
    monkeypatch.undo()
    assert runs.load_checkpoint(run)["global_step"] == 128
    assert not list(run.rglob("*.tmp"))
    resume(run, total_steps=256)
    assert metric_steps(run) == [64 * k for k in range(1, 5)]


_CLI = [
    "train", "--run-name", "k", "--task.num-envs", "4", "--task.nthread", "2", "--ppo.total-steps", "512",
    "--ppo.rollout-steps", "16", "--ppo.width", "32", "--ppo.blocks", "1", "--checkpoint-every", "2", "--no-progress",
]  # fmt: skip

# Where a kill can land: (crash point of the first `train`, crash point of a `--resume` after it).
KILL_POINTS = [
    ("start", None),
    ("locked", None),
    ("config_tmp", None),  # config.json half-written
    ("config_written", None),
    ("collected", None),  # in the first iteration, nothing logged
    ("metrics_row", None),  # a row logged, no checkpoint yet: a rerun must not repeat it
    ("checkpoint_tmp", None),  # the first checkpoint half-written
    ("checkpoint_written", None),  # the step file complete, latest.pt not yet
    ("latest_tmp:2", None),
    ("latest_written:2", None),  # before old step files are pruned
    ("metrics_row:3", None),  # rows past the last checkpoint
    ("checkpointed:2", "metrics_trim_tmp"),  # the resume killed while it trims the metrics
    ("checkpointed:2", "collected:2"),  # the resume killed in its second iteration
]


def _run_cli(tmp_path, args, crash):
    env = dict(os.environ, BIOMIMIC_CRASH_AT=crash)
    cmd = [sys.executable, "-m", "biomimic.cli", *args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)


def _signal_training(tmp_path, sig, ready, extra=()):
    """Start a long tiny training, send it `sig` once `ready(run)` holds; (exit status, stderr)."""
    run = tmp_path / "k"
    args = [*_CLI, "--runs-dir", str(tmp_path), "--ppo.total-steps", "100000", *extra]
    proc = subprocess.Popen([sys.executable, "-m", "biomimic.cli", *args], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while not ready(run) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def _resumes_without_gaps(run, step, metric_steps):
    resume(run, step + 128)
    assert metric_steps(run) == [64 * k for k in range(1, (step + 128) // 64 + 1)]


def test_ctrl_c_stops_a_run_with_a_message_and_it_resumes(tmp_path, metric_steps):
    code, err = _signal_training(tmp_path, signal.SIGINT, runs.has_checkpoint)
    assert code == 130, err[-2000:]
    assert "Traceback" not in err and "--resume" in err
    step = runs.load_checkpoint(tmp_path / "k")["global_step"]
    assert 0 < step < 100000
    _resumes_without_gaps(tmp_path / "k", step, metric_steps)


def test_sigterm_finishes_the_iteration_and_checkpoints_it(tmp_path, metric_steps):
    """What a cluster scheduler sends before it kills a job: nothing trained is lost."""

    def a_few_iterations_in(run):  # none of them due a checkpoint
        return (run / "metrics.csv").is_file() and len(metric_steps(run)) >= 3

    code, err = _signal_training(tmp_path, signal.SIGTERM, a_few_iterations_in, ["--checkpoint-every", "1000"])
    assert code == 143, err[-2000:]
    assert "stopped by SIGTERM" in err and "Traceback" not in err
    step = runs.load_checkpoint(tmp_path / "k")["global_step"]
    assert step == metric_steps(tmp_path / "k")[-1] and 0 < step < 100000  # the last iteration is in the checkpoint
    _resumes_without_gaps(tmp_path / "k", step, metric_steps)


@pytest.mark.parametrize("first,then", KILL_POINTS, ids=[f"{a}+{b}" if b else a for a, b in KILL_POINTS])
def test_a_run_killed_at_any_write_point_resumes_cleanly(tmp_path, first, then, tiny_config, metric_steps):
    run = tmp_path / "k"
    killed = _run_cli(tmp_path, [*_CLI, "--runs-dir", str(tmp_path)], first)
    assert killed.returncode == -9, killed.stderr[-2000:]
    if then:
        killed = _run_cli(tmp_path, ["train", "--resume", str(run)], then)
        assert killed.returncode == -9, killed.stderr[-2000:]
    # The user's next command: resume a run that has its config, else start it again.
    if (run / "config.json").is_file():
        resume(run)
    else:
        train(tiny_config(tmp_path, "k"))
    assert runs.load_checkpoint(run)["global_step"] == 512
    assert metric_steps(run) == [64 * k for k in range(1, 9)]  # none repeated, none missing
    assert not list(run.rglob("*.tmp"))
    with runs.RunLock(run):  # nobody holds the run any more
        pass


def test_ctrl_c_inside_torch_save_stays_an_interrupt(tmp_path, monkeypatch):
    """torch's zip writer, interrupted mid-write, raises a RuntimeError while closing (seen in CI:
    'unexpected pos 64 vs 0'), which hid the Ctrl-C behind a traceback and exit status 1."""

    def interrupted_save(state, f):
        try:
            raise KeyboardInterrupt
        finally:
            raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 64 vs 0")

    monkeypatch.setattr(runs.torch, "save", interrupted_save)
    with pytest.raises(KeyboardInterrupt):
        runs.save_checkpoint(tmp_path, {"global_step": 64}, 64)
    assert not list(tmp_path.rglob("*.pt"))  # nothing half-written left behind
