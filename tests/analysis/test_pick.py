"""`train --keep-every` keeps candidate checkpoints for good, and `pick-checkpoint` ranks them by
one evaluation each."""

import dataclasses
import json

import pytest

from biomimic.analysis.evaluate import evaluate
from biomimic.analysis.pick import candidates, pick_checkpoint
from biomimic.cli import main
from biomimic.errors import ConfigError
from biomimic.learn.train import resume, train
from biomimic.runs import kept_steps


@pytest.fixture(scope="module")
def kept_run(tmp_path_factory, tiny_config):
    cfg = tiny_config(tmp_path_factory.mktemp("runs"), "kept", total=512)  # a checkpoint every 128 steps
    return train(dataclasses.replace(cfg, keep_every=200))


def test_the_first_checkpoint_past_each_multiple_is_kept(kept_run):
    assert kept_steps(kept_run) == [128, 256, 512]  # 384 is the second one past 200 x 1
    assert len(list((kept_run / "checkpoints").glob("step_*.pt"))) == 3  # the rotated ones: 256, 384, 512
    resume(kept_run, total_steps=768)  # the setting lasts through a resume
    assert kept_steps(kept_run) == [128, 256, 512, 640]


def test_a_negative_keep_every_is_refused(tmp_path, tiny_config):
    with pytest.raises(ConfigError, match="--keep-every"):
        train(dataclasses.replace(tiny_config(tmp_path), keep_every=-1))


def test_checkpoints_are_ranked_by_success_then_error(kept_run):
    evaluation = {"num_envs": 2, "episode_steps": 20, "seed": 3, "whole_clips": True}
    result = pick_checkpoint(kept_run, "kept_*", progress=False, **evaluation)
    ranked = result["ranked"]
    assert sorted(r["step"] for r in ranked) == kept_steps(kept_run) and result["best"] == ranked[0]["checkpoint"]
    keys = [(-r["success_rate"], r["mpjpe_mm"]) for r in ranked]
    assert keys == sorted(keys)
    alone = evaluate(kept_run, checkpoint=ranked[-1]["checkpoint"], progress=False, **evaluation)
    assert ranked[-1]["mpjpe_mm"] == pytest.approx(alone["mpjpe_mm"])  # the same evaluation as `eval`
    assert "latest.pt" not in candidates(kept_run)


def test_the_cli_writes_the_ranking_and_names_a_pattern_that_matches_nothing(kept_run, capsys):
    args = ["pick-checkpoint", str(kept_run), "--num-envs", "2", "--episode-steps", "10", "--pattern", "step_*"]
    assert main(args) == 0
    written = json.loads((kept_run / "checkpoints.json").read_text())
    assert [r["step"] for r in written["ranked"]] != [] and "best: step_" in capsys.readouterr().out
    assert main([*args[:-1], "nothing_*"]) == 2
    assert "no checkpoint matches 'nothing_*'" in capsys.readouterr().err
