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
    from biomimic.motion.library import load_motion

    walk = tmp_path / "my_walk.npz"
    load_motion("walk", "legs22").save(walk)
    args = ["train-gait", "walk-level", "--total-steps", "4096", "--runs-dir", str(tmp_path), "--run-name", "t"]
    assert (
        main(
            [*args, "--motion", str(walk), "--angle-weight", "0.5", "--effort-weight", "0.1"]
            + ["--max-action-std", "0.05"]
            + ["--angle-joint-weights", "1", "1", "4", "1", "--noise-correlation", "0.9", "--no-progress"]
        )
        == 0
    )
    cfg = json.loads((tmp_path / "t" / "config.json").read_text())
    assert cfg["task"]["gait"]["angle_weight"] == 0.5 and cfg["task"]["gait"]["effort_weight"] == 0.1
    assert cfg["task"]["gait"]["angle_joint_weights"] == [1.0, 1.0, 4.0, 1.0]
    assert cfg["ppo"]["max_action_std"] == 0.05 and cfg["ppo"]["noise_correlation"] == 0.9
    assert cfg["task"]["motion"] == str(walk.resolve())


def test_train_gait_names_a_missing_reference_walk(tmp_path):
    result = _run("train-gait", "walk-level", "--motion", str(tmp_path / "nowalk.npz"), "--runs-dir", str(tmp_path))
    assert result.returncode == 2
    assert "nowalk.npz': no such file" in result.stderr and "Traceback" not in result.stderr
    assert not any(tmp_path.iterdir())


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


def _one_error_line(stderr: str) -> str:
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in stderr, stderr[-3000:]
    return errors[0]


TINY = ["--task.num-envs", "2", "--task.nthread", "1", "--ppo.rollout-steps", "8", "--ppo.width", "16"]
TINY += ["--ppo.blocks", "1", "--no-progress"]


@pytest.mark.parametrize("count", ["0", "-5"])
def test_no_environments_is_one_error_line(tmp_path, count):
    result = _run("train", "--task.num-envs", count, "--runs-dir", str(tmp_path))
    assert result.returncode == 2
    assert "--task.num-envs must be at least 1" in _one_error_line(result.stderr)
    assert not any(tmp_path.iterdir())


def test_total_steps_without_resume_sets_the_run_length(tmp_path):
    result = _run("train", *TINY, "--total-steps", "32", "--runs-dir", str(tmp_path), "--run-name", "r")
    assert result.returncode == 0, result.stderr
    assert "building the legs22 task" in result.stderr  # said before the slow start-up
    assert json.loads((tmp_path / "r" / "config.json").read_text())["ppo"]["total_steps"] == 32
    assert (tmp_path / "r" / "metrics.csv").read_text().splitlines()[-1].startswith("32,")


def test_plot_without_metrics_is_one_error_line(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    result = _run("plot", str(run))
    assert result.returncode == 2 and "no metrics.csv" in _one_error_line(result.stderr)


def test_a_broken_config_is_one_error_line(tmp_path):
    import shutil

    from biomimic.runs import shipped_policy

    run = tmp_path / "run"
    shutil.copytree(shipped_policy("legs22-walk"), run)
    (run / "config.json").write_text('{"task": {"num_envs": 4,')
    for args in (["eval", str(run)], ["train", "--resume", str(run)], ["render", str(run)]):
        result = _run(*args)
        assert result.returncode == 2 and "not valid JSON" in _one_error_line(result.stderr)


def test_a_read_only_output_folder_fails_before_the_work(tmp_path):
    """A real read-only filesystem (a tmpfs mounted read-only in a private mount namespace)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    command = f"{sys.executable} -m biomimic.cli eval legs22-walk --out {ro}/e.json"
    inner = f"mount -t tmpfs -o ro none {ro} && exec {command}"
    result = subprocess.run(["unshare", "-rm", "sh", "-c", inner], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert "cannot write here" in _one_error_line(result.stderr) and "success_rate" not in result.stdout


def test_a_full_disk_is_one_error_line(tmp_path, monkeypatch, capsys):
    import errno

    import torch

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", full)
    assert main(["train", *TINY, "--total-steps", "16", "--runs-dir", str(tmp_path), "--run-name", "f"]) == 2
    assert "No space left on device" in _one_error_line(capsys.readouterr().err)
    assert not list(tmp_path.rglob("*.tmp"))


def test_shipped_policy_names_work_for_eval_render_and_plot(tmp_path, monkeypatch):
    from biomimic.runs import shipped_policy

    monkeypatch.chdir(tmp_path)
    assert main(["eval", "legs22-walk", "--num-envs", "2", "--episode-steps", "5"]) == 0
    assert json.loads((tmp_path / "eval-legs22-walk.json").read_text())["episodes"] == 2
    assert main(["plot", "walk-level"]) == 0 and (tmp_path / "learning_curves-walk-level.png").is_file()
    assert main(["render", "walk-level", "--seconds", "0.1", "--width", "64", "--height", "48"]) == 0
    assert (tmp_path / "policy-walk-level.mp4").stat().st_size > 0
    assert not (shipped_policy("legs22-walk") / "eval.json").exists()


def test_motion_info_measures_the_bundled_walk_with_its_own_stance_labels(capsys):
    from biomimic.motion.library import bundled_motion_path

    assert main(["motion-info", str(bundled_motion_path("legs22"))]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["stance_from"] == "the motion's own stance labels"
    slide, recorded = info["contact_quality"]["max_stance_slide_m"], info["metadata"]["contact_quality"]
    assert slide == pytest.approx(recorded["max_stance_slide_m"], abs=1e-6) and slide < 0.02


def test_build_walk_writes_only_where_it_is_told(tmp_path):
    from biomimic.motion.library import bundled_motion_path

    before = bundled_motion_path("legs22").stat().st_mtime_ns
    result = _run("build-walk")
    assert result.returncode == 2 and "required" in result.stderr.lower()
    assert bundled_motion_path("legs22").stat().st_mtime_ns == before
