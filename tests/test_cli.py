import json
import subprocess
import sys

import pytest

from biomimic.cli import COMMANDS, main


def _run(*args):
    return subprocess.run([sys.executable, "-m", "biomimic.cli", *args], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help(command):
    result = _run(*([command] if command else []), "--help")
    assert result.returncode == 0, result.stderr
    assert "usage" in result.stdout


def test_bodies_lists_counts(capsys):
    assert main(["bodies"]) == 0
    out = capsys.readouterr().out
    legs = next(line for line in out.splitlines() if line.startswith("legs22"))
    assert legs.split()[1:3] == ["14", "9"] and " 22 " in legs
    for name in ("myolegs", "myofullbody", "bimanual"):
        assert name in out


def test_unknown_body_is_a_clear_error(tmp_path):
    result = _run("train", "--task.body", "legs99", "--runs-dir", str(tmp_path), "--no-progress")
    assert result.returncode == 2
    assert "unknown body 'legs99'" in result.stderr and "Traceback" not in result.stderr
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_bad_motion_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"nope")
    result = _run("motion-info", str(bad))
    assert result.returncode == 2 and "not a readable .npz" in result.stderr


def test_a_setting_with_no_meaning_is_a_clear_error(tmp_path):
    result = _run("train", "--task.sampling", "sometimes", "--runs-dir", str(tmp_path), "--no-progress")
    assert result.returncode == 2
    assert "sampling must be one of" in result.stderr and "Traceback" not in result.stderr


def test_train_gait_overrides_reach_the_run_config(tmp_path):
    args = ["train-gait", "walk-level", "--total-steps", "4096", "--runs-dir", str(tmp_path), "--run-name", "t"]
    assert (
        main(
            [*args, "--angle-weight", "0.5", "--effort-weight", "0.1", "--max-action-std", "0.05"]
            + ["--angle-joint-weights", "1", "1", "4", "1", "--noise-correlation", "0.9", "--no-progress"]
        )
        == 0
    )
    cfg = json.loads((tmp_path / "t" / "config.json").read_text())
    assert cfg["task"]["gait"]["angle_weight"] == 0.5 and cfg["task"]["gait"]["effort_weight"] == 0.1
    assert cfg["task"]["gait"]["angle_joint_weights"] == [1.0, 1.0, 4.0, 1.0]
    assert cfg["ppo"]["max_action_std"] == 0.05 and cfg["ppo"]["noise_correlation"] == 0.9


def test_train_gait_rejects_tracking_terms_for_the_thesis_recipe(tmp_path):
    result = _run(
        "train-gait", "walk-level", "--recipe", "thesis", "--angle-weight", "0.3", "--runs-dir", str(tmp_path)
    )
    assert result.returncode == 2
    assert "angle_weight belong to the tracking recipe" in result.stderr and "Traceback" not in result.stderr
    assert not any(tmp_path.iterdir())


def test_gait_takes_a_shipped_policy_name_and_writes_outside_the_package(tmp_path, monkeypatch):
    from biomimic.runs import shipped_policy

    monkeypatch.chdir(tmp_path)
    assert main(["gait", "walk-level", "--terrain", "level", "--episodes", "1", "--seconds", "2"]) == 0
    assert (tmp_path / "gait-walk-level" / "report.md").is_file()
    assert not (shipped_policy("walk-level") / "gait").exists()
