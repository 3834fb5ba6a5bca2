"""The pair evaluation and the ablation command on tiny runs: every condition and baseline in
the table, the baselines doing what they say, ablation arms trained once and resumed."""

import dataclasses
import json

import pytest

from biomimic.analysis.assist_eval import conditions, evaluate_pair
from biomimic.analysis.plots import plot_learning_curves
from biomimic.errors import ConfigError
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig, train
from biomimic.studies.assist.ablation import AblationConfig, arm_task, run_ablation
from biomimic.tasks import ImitationConfig
from biomimic.tasks.impairment import HHI_ASSIST, PUBLIC
from biomimic.tasks.recipes import AssistConfig

TINY = PPOConfig(total_steps=32, rollout_steps=8, width=16, blocks=1)


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    root = tmp_path_factory.mktemp("prior")
    cfg = TrainConfig(task=ImitationConfig(body="humanoid", num_envs=4, nthread=1), runs_dir=str(root),
                      run_name="prior", ppo=TINY, progress=False)  # fmt: skip
    return train(cfg)


def test_robustness_conditions_scale_the_trained_impairment():
    rows = conditions(PUBLIC)
    assert rows["recipient mass x1.5"]["impairment"].mass == pytest.approx(0.7 * 1.5)
    weaker = rows["recipient gains x0.5"]["impairment"]
    assert weaker.for_group(weaker.gain, "knees", 1.0) == pytest.approx(0.25)
    assert weaker.for_group(weaker.gain, "shoulders", 1.0) == pytest.approx(0.5)
    hips = rows["recipient hip torque x0.5"]["impairment"]
    assert hips.for_group(hips.torque_limit, "hips", 0) == pytest.approx(40.0)
    assert hips.for_group(hips.torque_limit, "knees", 0) == pytest.approx(80.0)
    assert {"replayed recipient", "passive recipient", "passive supporter"} <= set(rows)


def test_ablation_arms_train_once_and_the_table_holds_every_condition(tmp_path, prior):
    cfg = AblationConfig(prior=str(prior), out=tmp_path / "ab", arms=("full", "no-prior"), total_steps=32,
                         task=AssistConfig(num_envs=4, nthread=1), ppo=TINY, episodes=2, progress=False)  # fmt: skip
    result = run_ablation(cfg)
    full = result["arms"]["full"]["conditions"]
    assert len(full) == 8
    assert list(result["arms"]["no-prior"]["conditions"]) == ["trained dynamics", "passive supporter"]
    assert (
        full["passive recipient"]["recipient_peak_torque_nm"]
        < 0.01
        < full["trained dynamics"]["recipient_peak_torque_nm"]
    )
    # A baseline's passive person tracks nothing, so it never ends an episode; the other one does.
    assert full["passive supporter"]["ended_by_supporter"] == 0 < full["passive supporter"]["ended_by_recipient"]
    assert full["passive recipient"]["ended_by_recipient"] == 0 < full["passive recipient"]["ended_by_supporter"]
    # The replayed recipient is its reference: no tracking error of its own (to float precision).
    assert full["replayed recipient"]["recipient_mpjpe_mm"] < 1.0 < full["trained dynamics"]["recipient_mpjpe_mm"]
    assert json.loads((tmp_path / "ab" / "ablation.json").read_text())["arms"].keys() == {"full", "no-prior"}
    assert "no-prior" in (tmp_path / "ab" / "ablation.md").read_text()
    assert (tmp_path / "ab" / "ablation_curves.png").stat().st_size > 10_000  # the arms' learning curves
    with pytest.raises(ConfigError, match="no evaluation conditions named \\['passive helper'\\]"):
        evaluate_pair(tmp_path / "ab" / "runs" / "full", 2, only=("passive helper",))
    checkpoint = tmp_path / "ab" / "runs" / "full" / "checkpoints" / "latest.pt"
    stamp = checkpoint.stat().st_mtime_ns
    run_ablation(AblationConfig(**{**vars(cfg), "arms": ("full",)}))
    assert checkpoint.stat().st_mtime_ns == stamp  # trained to the budget already: only evaluated


def test_a_next_stage_starts_each_arm_from_the_same_arm_of_the_study_before(tmp_path, prior):
    first = AblationConfig(prior=str(prior), out=tmp_path / "ab", arms=("full", "no-prior"), total_steps=32,
                           task=AssistConfig(num_envs=4, nthread=1), ppo=TINY, episodes=2, progress=False)  # fmt: skip
    run_ablation(first)
    harder = dataclasses.replace(first.task, impairment=HHI_ASSIST)
    second = dataclasses.replace(first, prior="", after=str(first.out), out=tmp_path / "hhi", task=harder)
    result = run_ablation(second)
    for arm in ("full", "no-prior"):
        config = json.loads((second.out / "runs" / arm / "config.json").read_text())
        assert config["init_from"] == str(first.out / "runs" / arm)
        assert config["task"]["impairment"]["torque_limit"] == {"hips": 20.0, "trunk": 40.0}
    assert result["after"] == str(first.out) and "after each arm of" in (second.out / "ablation.md").read_text()
    with pytest.raises(ConfigError, match="no trained run for arms \\['no-sharing'\\]"):
        run_ablation(dataclasses.replace(second, arms=("full", "no-sharing"), out=tmp_path / "x"))


def test_each_arm_takes_one_part_out():
    task = AssistConfig()
    assert arm_task("no-contact", task).contact.gate == 0 and task.contact.gate == 0.4
    assert arm_task("no-retarget", task).retarget_gate == 0
    assert arm_task("no-sharing", task).reward_share == 0
    assert arm_task("full", task) == task and arm_task("no-prior", task) == task


def test_the_pair_trains_with_its_noise_capped():
    from biomimic.studies.assist.cli import AssistTrainConfig

    assert AssistTrainConfig().ppo.max_action_std == AblationConfig().ppo.max_action_std == 0.1


def test_evaluate_pair_plays_the_whole_clip(prior, tmp_path, capsys):
    cfg = TrainConfig(task=AssistConfig(num_envs=4, nthread=1), runs_dir=str(tmp_path), run_name="pair", ppo=TINY,
                      progress=False, init_from=str(prior))  # fmt: skip
    run = train(cfg)
    result = evaluate_pair(run, episodes=2, robustness=False, baselines=False)
    row = result["conditions"]["trained dynamics"]
    assert plot_learning_curves(run).stat().st_size > 10_000  # the pair's panels
    assert row["clip_steps"] == 174 and 0 < row["episode_length_mean"] <= 174
    assert 0 <= row["success_rate"] <= 1 and row["mpjpe_mm"] > 0
    assert result["actions"] == "mean"
    assert 0 <= row["ended_by_supporter"] <= 1 and 0 <= row["ended_by_recipient"] <= 1
    noisy = evaluate_pair(run, episodes=2, robustness=False, baselines=False, sample_actions=True)
    assert noisy["actions"] == "sampled"  # the training noise (std 0.37 rad here) changes what happens
    assert noisy["conditions"]["trained dynamics"]["mpjpe_mm"] != pytest.approx(row["mpjpe_mm"], rel=1e-3)

    # On other pair clips (a specialist on every clip a generalist covers): episode i plays clip i mod K.
    from biomimic.motion.help_up import help_up_pair

    clips = tmp_path / "clips"
    for tempo, name in ((1.0, "a"), (1.2, "b")):
        help_up_pair(tempo=tempo, name=name)[0].save(clips / f"{name}.npz")
    other = evaluate_pair(run, episodes=4, robustness=False, baselines=False, motion=str(clips))
    per_clip = other["conditions"]["trained dynamics"]["per_clip"]
    assert other["motion"] == str(clips) and list(per_clip) == ["a", "b"]
    assert [c["episodes"] for c in per_clip.values()] == [2, 2]
    assert per_clip["a"]["clip_steps"] == 174 < per_clip["b"]["clip_steps"]

    from biomimic.cli import main

    assert main(["eval", str(run), "--split", "test"]) == 2  # whole pair clips only: refused by name
    assert main(["pick-checkpoint", str(run)]) == 2  # ranks single-person runs only
    assert "is a pair run" in capsys.readouterr().err


def test_demo_assist_plays_the_shipped_pair_policy(tmp_path, capsys):
    from biomimic.cli import main

    out = tmp_path / "demo"
    assert main(["demo", "assist", "--out", str(out), "--assist-episodes", "4", "--assist-video-seconds", "0.3"]) == 0
    result = json.loads((out / "assist.json").read_text())
    assert list(result["conditions"]) == ["trained dynamics", "recipient mass x1.2", "passive supporter"]
    assert result["episodes"] == 4 and (out / "assist.mp4").stat().st_size > 1000
    assert "| trained dynamics |" in capsys.readouterr().out
