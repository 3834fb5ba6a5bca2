"""DAgger: specialists on their own clips label the states a student visits on all of them; the
student is a regular run that `load_policy` reads, and its imitation loss falls."""

import csv

import pytest
import torch

from biomimic.analysis.policy import load_policy
from biomimic.learn.distill import DistillConfig, _teachers, distill
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig, train
from biomimic.motion.help_up import help_up_variants
from biomimic.runs import load_checkpoint
from biomimic.tasks import make_task
from biomimic.tasks.recipes import AssistConfig

TINY = PPOConfig(total_steps=32, rollout_steps=8, width=16, blocks=1)


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    root = tmp_path_factory.mktemp("clips")
    for k, pair in enumerate(help_up_variants(2)):
        pair.save(root / f"group{k}" / f"{pair.metadata['name']}.npz")
        pair.save(root / "all" / f"{pair.metadata['name']}.npz")
    return root


@pytest.fixture(scope="module")
def specialists(clips, tmp_path_factory):
    """Two tiny runs, one per clip, their actors' last layer scaled up so that their actions
    are of order one (a freshly initialized actor's are near zero, nothing to learn from)."""
    runs = tmp_path_factory.mktemp("runs")
    out = []
    for k in range(2):
        task = AssistConfig(motion=str(clips / f"group{k}"), num_envs=4, nthread=1, seed=k)
        run = train(TrainConfig(task=task, ppo=TINY, runs_dir=str(runs), run_name=f"s{k}", progress=False))
        path = run / "checkpoints" / "latest.pt"
        state = load_checkpoint(run)
        for group in state["groups"].values():
            group["ppo"]["agent"]["actor.out.1.weight"] *= 100.0
        torch.save(state, path)
        out.append(str(run))
    return out


def test_each_environment_is_taught_by_the_specialist_of_its_clip(clips, specialists):
    cfg = DistillConfig(
        teachers=tuple(specialists), task=AssistConfig(motion=str(clips / "all"), num_envs=4, nthread=1)
    )
    task = make_task(cfg.task)
    teachers, owner = _teachers(cfg, task)
    assert owner.tolist() == [0, 1] and len(teachers["supporter"]) == 2
    a, b = (t.act_deterministic(task.reset()["recipient"]) for t in teachers["recipient"])
    assert not torch.allclose(a, b)  # two different teachers


def test_a_student_distilled_from_two_specialists(clips, specialists, tmp_path):
    task = AssistConfig(motion=str(clips / "all"), num_envs=4, nthread=1)
    cfg = DistillConfig(teachers=tuple(specialists), task=task, ppo=PPOConfig(width=16, blocks=1, learning_rate=1e-3),
                        iterations=6, rollout_steps=8, runs_dir=str(tmp_path), run_name="student", checkpoint_every=3,
                        progress=False)  # fmt: skip
    run = distill(cfg)
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    beta = [float(r["beta"]) for r in rows]
    assert beta[0] == 1.0 and beta[-1] == 0.0 and all(a >= b for a, b in zip(beta, beta[1:], strict=False))
    for role in ("supporter", "recipient"):
        loss = [float(r[f"imitation_loss_{role}"]) for r in rows]
        assert loss[-1] < 0.7 * loss[0]  # 0.72 -> 0.42 in six iterations, seed 0
    _, task, policies = load_policy(run, 2, 10, 0)
    assert set(policies) == {"supporter", "recipient"} and task.clip_names == ["help_up_00", "help_up_01"]
    with pytest.raises(Exception, match="already holds a run"):
        distill(cfg)
