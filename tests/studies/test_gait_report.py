"""`biomimic gait` and `biomimic demo` end to end on the shipped policy (short episodes)."""

import json
import shutil

import numpy as np

from biomimic.cli import main
from biomimic.runs import load_checkpoint, shipped_policies, shipped_policy
from biomimic.studies.gait.evaluate import GaitEvalConfig
from biomimic.studies.gait.report import gait_report


def test_shipped_policies_are_run_folders_and_the_presets_start_from_them():
    from biomimic.learn.train import load_run_config
    from biomimic.runs import resolve_run as resolve_policy
    from biomimic.studies.gait.presets import PRESETS, preset

    assert {"legs22-walk", "walk-level", "walk-rough"} <= set(shipped_policies())
    for name in shipped_policies():
        path = shipped_policy(name)
        assert (path / "config.json").is_file() and (path / "checkpoints" / "latest.pt").is_file()
        # Small files: a policy group (actor, critic, normalizer; no optimizer) of at most 5 MB.
        groups = len(load_checkpoint(path).get("groups", {"": 0}))
        assert (path / "checkpoints" / "latest.pt").stat().st_size < 5_000_000 * groups
    for name in PRESETS:
        assert resolve_policy(preset(name).init_from) == shipped_policy(preset(name).init_from)
    assert load_run_config(shipped_policy("walk-rough")).task.terrain == "rough"


def test_gait_report_on_both_terrains(tmp_path):
    run = tmp_path / "run"
    shutil.copytree(shipped_policy("legs22-walk"), run)
    path, results = gait_report(
        run,
        ("level", "rough"),
        GaitEvalConfig(episodes=2, seconds=2.0, start_sweep=4, sweep_seconds=1.0),
        tmp_path / "gait",
        False,
    )
    text = path.read_text()
    headings = ("Survival", "Start robustness", "Joint angles, level", "Joint angles, rough", "Muscle activation")
    for heading in (*headings, "Learning curves"):
        assert heading in text
    for png in ("angles_level.png", "angles_rough.png", "activation_rough.png", "learning_curves_run.png"):
        assert (tmp_path / "gait" / png).stat().st_size > 1000
    saved = json.loads((tmp_path / "gait" / "gait.json").read_text())
    assert set(saved) == {"level", "rough"} and len(saved["level"]["episodes"]) == 2
    assert all(0 < ep["survival_s"] <= 2.0 for ep in saved["rough"]["episodes"])
    assert set(results["level"]["activation"]) == set(results["rough"]["activation"])
    sweep = saved["level"]["start_sweep"]
    assert sweep["starts"] == 4 and 0 <= sweep["walked"] <= 4
    assert len(sweep["failed_phase_pct"]) == 4 - sweep["walked"]
    assert np.ptp(np.diff(sweep["start_frames"])) <= 1  # spread evenly over the walk
    assert set(sweep["failed_start_frames"]) <= set(sweep["start_frames"])
    assert all(0 <= p < 100 for p in sweep["failed_phase_pct"])


def test_study_report_puts_the_recipes_and_terrains_side_by_side(tmp_path, capsys):
    from biomimic.learn.train import train
    from biomimic.studies.gait.presets import preset

    cfg = preset("walk-level", recipe="thesis")
    cfg.task.num_envs, cfg.task.nthread, cfg.ppo.total_steps, cfg.ppo.rollout_steps = 4, 1, 4 * 16, 16
    cfg.runs_dir, cfg.run_name, cfg.progress = str(tmp_path), "thesis", False
    thesis = train(cfg)
    out = tmp_path / "study"
    args = ["gait-study", "--walk-level", "legs22-walk", "--walk-rough", str(shipped_policy("legs22-walk"))]
    args += ["--thesis", str(thesis), "--episodes", "2", "--seconds", "1", "--out", str(out)]
    assert main(args) == 0
    text = (out / "report.md").read_text()
    saved = json.loads((out / "gait.json").read_text())
    labels = [f"{p} on {t}" for p in ("walk-level", "walk-rough", "thesis") for t in ("level", "rough")]
    assert list(saved) == labels
    for label in labels:
        assert f"## Joint angles, {label}" in text and f"| {label} |" in text
    for name in ("walk-level", "walk-rough", "thesis"):
        assert f"## Muscle activation, {name} on rough vs {name} on level" in text
        assert (out / f"activation_{name}_on_rough.png").is_file()
    targets = text.split("## Against the study's targets")[1].split("##")[0]
    assert "- walk-level on level: 2/2 episodes walk the full time (target 2/2): met" in targets
    assert "walk-rough on rough:" in targets and "stance-muscle activation" in targets
    assert "walk-level on rough (the thesis' experiment, no target)" in targets
    assert "walk-level on level: 2/2" in capsys.readouterr().out
    assert main(["gait-study", "--walk-level", str(tmp_path / "nothing" / "here")]) == 2


def test_demo_writes_a_video_and_a_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--episodes", "2", "--seconds", "1", "--video-seconds", "0.4"]) == 0
    assert (out / "report.md").is_file()
    assert (out / "walk-level.mp4").stat().st_size > 1000 and (out / "walk-rough.mp4").stat().st_size > 1000
    assert "level:" in capsys.readouterr().out


def test_export_policy_writes_a_small_run_folder(tmp_path):
    from biomimic.learn.train import TrainConfig, load_run_config, train
    from biomimic.runs import export_policy, load_checkpoint, resolve_run
    from biomimic.tasks.config import ImitationConfig

    cfg = TrainConfig(task=ImitationConfig(num_envs=4, nthread=1), runs_dir=str(tmp_path), run_name="r", progress=False)
    cfg.ppo.total_steps, cfg.ppo.rollout_steps = 4 * 16, 16
    run = train(cfg)
    config = json.loads((run / "config.json").read_text())
    config["init_from"] = str(tmp_path / "elsewhere" / "base-run")  # as if fine-tuned from a run here
    (run / "config.json").write_text(json.dumps(config))
    out = export_policy(run, tmp_path / "shipped", note="test")
    state = load_checkpoint(out)
    assert "optimizer" not in state["groups"]["legs22"]["ppo"] and state["global_step"] == 64
    assert load_run_config(out).runs_dir == "runs"
    assert load_run_config(out).init_from == "base-run"  # no path of the exporting machine
    info = json.loads((out / "policy.json").read_text())
    assert info["exported_from"] == "r"
    assert info["lineage"] == [{"run": "base-run", "steps": None}, {"run": "r", "steps": 64}]  # its start is gone
    assert "steps_with_starts" not in info
    config["init_from"] = "legs22-walk"  # a fine-tune of a shipped policy sums both trainings
    (run / "config.json").write_text(json.dumps(config))
    shipped = json.loads((resolve_run("legs22-walk") / "policy.json").read_text())["global_step"]
    info = json.loads((export_policy(run, tmp_path / "again") / "policy.json").read_text())
    assert info["lineage"] == [{"run": "legs22-walk", "steps": shipped}, {"run": "r", "steps": 64}]
    assert info["steps_with_starts"] == shipped + 64


def test_export_of_a_fine_tune_keeps_every_stage(tmp_path):
    """A fine-tune's export names each stage with the steps it had when the next began (even
    where the start trained on afterwards) and carries every stage's learning curves in one
    metrics.csv, later stages' steps after the earlier ones."""
    import csv
    import dataclasses

    from biomimic.learn.train import TrainConfig, resume, train
    from biomimic.runs import export_policy
    from biomimic.tasks.config import ImitationConfig

    base = TrainConfig(
        task=ImitationConfig(num_envs=4, nthread=1), runs_dir=str(tmp_path), run_name="a", progress=False
    )
    base.ppo.total_steps, base.ppo.rollout_steps = 128, 16
    first = train(base)
    tune = dataclasses.replace(base, run_name="b", init_from=str(first))
    tune.ppo = dataclasses.replace(base.ppo, total_steps=64)
    second = train(tune)
    resume(first, total_steps=192)  # the start goes on after the fine-tune began
    with (first / "metrics.csv").open() as f:  # as if written by a version without the sps column
        old = [{k: v for k, v in r.items() if k != "sps"} for r in csv.DictReader(f)]
    with (first / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(old[0]))
        writer.writeheader()
        writer.writerows(old)
    info = json.loads((export_policy(second, tmp_path / "shipped") / "policy.json").read_text())
    assert info["lineage"] == [{"run": "a", "steps": 128}, {"run": "b", "steps": 64}]
    assert info["steps_with_starts"] == 192 and info["metrics"] == "every stage"
    with (tmp_path / "shipped" / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [64, 128, 192] and [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert [r["sps"] for r in rows[:2]] == ["nan", "nan"] and float(rows[2]["sps"]) > 0  # the last stage's columns
    third = train(dataclasses.replace(tune, run_name="c", init_from=str(tmp_path / "shipped")))  # from the export
    info = json.loads((export_policy(third, tmp_path / "third") / "policy.json").read_text())
    assert info["lineage"] == [{"run": "a", "steps": 128}, {"run": "b", "steps": 64}, {"run": "c", "steps": 64}]
    assert info["metrics"] == "every stage"  # the shipped start's file held the stages before it
    with (tmp_path / "third" / "metrics.csv").open() as f:
        assert [int(r["step"]) for r in csv.DictReader(f)] == [64, 128, 192, 256]
    chosen = export_policy(first, tmp_path / "chosen", checkpoint="step_0000000128.pt")  # one evaluation picked
    info = json.loads((chosen / "policy.json").read_text())
    assert info["global_step"] == 128 and info["checkpoint"] == "step_0000000128.pt"
    assert info["lineage"] == [{"run": "a", "steps": 128}] and info["metrics"] == "this run's"
    assert [line.split(",")[0] for line in (chosen / "metrics.csv").read_text().split()[1:]] == ["64", "128"]
