"""AssistMimic's ablations as one command: the full method and four runs each without one of its
parts (prior initialization, the contact term, dynamic retargeting, reward sharing), trained
with the same budget and evaluated with the same table (`analysis/assist_eval.py`); the full
method's row set also holds the robustness conditions and the baselines.

Each arm is a run folder under `<out>/runs/`; a killed study resumes each arm from its last
checkpoint, and an arm already trained to the budget is only evaluated."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from biomimic import runs
from biomimic.atomic import write_atomic
from biomimic.errors import ConfigError
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig, resume, train
from biomimic.tasks.recipes import AssistConfig

ARMS = ("full", "no-prior", "no-contact", "no-retarget", "no-sharing")


def arm_task(arm: str, task: AssistConfig) -> AssistConfig:
    """The task of one arm: the full method's with one part taken out."""
    if arm == "no-contact":  # the hands track their references everywhere
        return dataclasses.replace(task, contact=dataclasses.replace(task.contact, gate=0.0))
    if arm == "no-retarget":
        return dataclasses.replace(task, retarget_gate=0.0)
    if arm == "no-sharing":
        return dataclasses.replace(task, reward_share=0.0)
    return task


def pair_ppo() -> PPOConfig:
    """PPO for the pair: the action noise capped at 0.1 rad on every PD target. The evaluation
    plays the mean action; at the default's 0.34 rad a policy learns to rise through its own
    noise, which softens the joints the way weaker gains do, and its mean actions then fail
    (docs/assist.md: the 6.33 M-step run, 1 % success; the same policy fine-tuned at 0.1 went
    from 51 to 87 % in 0.33 M steps). PHC, whose tracking prior AssistMimic starts from, keeps
    its noise fixed at exp(-2.9) = 0.055."""
    return PPOConfig(max_action_std=0.1)


@dataclass
class AblationConfig:
    prior: str = ""
    """The single-person tracking run (or shipped policy) both agents start from; every arm but
    'no-prior' needs it."""
    after: str = ""
    """An earlier ablation study's folder: each arm starts from that study's run of the same arm
    (a curriculum's next stage, e.g. a harder impairment; every arm keeps what it lacks), and
    --prior is not needed."""
    out: Path = Path("assist-ablation")
    arms: tuple[str, ...] = ARMS
    total_steps: int = 2_000_000
    """Environment steps per arm."""
    task: AssistConfig = field(default_factory=AssistConfig)
    ppo: PPOConfig = field(default_factory=pair_ppo)
    episodes: int = 100
    """Evaluation episodes per condition."""
    progress: bool = True


def _train_arm(cfg: AblationConfig, arm: str) -> Path:
    run_dir = cfg.out / "runs" / arm
    ppo = dataclasses.replace(cfg.ppo, total_steps=cfg.total_steps)
    if runs.has_checkpoint(run_dir):
        state = runs.newest_checkpoint(run_dir)
        if state is not None and state["global_step"] >= cfg.total_steps:
            return run_dir
        return resume(run_dir, cfg.total_steps)
    train_cfg = TrainConfig(
        task=arm_task(arm, cfg.task), ppo=ppo, runs_dir=str(cfg.out / "runs"), run_name=arm,
        init_from=_start_of(cfg, arm), progress=cfg.progress,
    )  # fmt: skip
    return train(train_cfg)


def _start_of(cfg: AblationConfig, arm: str) -> str:
    if cfg.after:
        return str(Path(cfg.after) / "runs" / arm)
    return "" if arm == "no-prior" else cfg.prior


def run_ablation(cfg: AblationConfig) -> dict:
    from biomimic.analysis.assist_eval import evaluate_pair
    from biomimic.analysis.plots import plot_runs_together

    unknown = [a for a in cfg.arms if a not in ARMS]
    if unknown:
        raise ConfigError(f"unknown ablation arms {unknown}; arms: {', '.join(ARMS)}")
    if cfg.after:
        missing = [a for a in cfg.arms if not runs.has_checkpoint(Path(_start_of(cfg, a)))]
        if missing:
            raise ConfigError(f"--after {cfg.after}: no trained run for arms {missing} under {cfg.after}/runs")
    elif not cfg.prior and any(a != "no-prior" for a in cfg.arms):
        raise ConfigError("--prior names the single-person tracking run the agents start from")
    cfg.out.mkdir(parents=True, exist_ok=True)
    result = {"total_steps": cfg.total_steps, "prior": cfg.prior, "after": cfg.after, "arms": {}}
    for arm in cfg.arms:
        run_dir = _train_arm(cfg, arm)
        # Every arm's recipient also with its supporter passive: whether that arm's pair assists.
        only = () if arm == "full" else ("trained dynamics", "passive supporter")
        result["arms"][arm] = evaluate_pair(run_dir, cfg.episodes, only=only)
        write_atomic(cfg.out / "ablation.json", json.dumps(result, indent=2))  # each arm as soon as it is in
    write_atomic(cfg.out / "ablation.md", format_ablation(result))
    arms = {arm: cfg.out / "runs" / arm for arm in cfg.arms}
    plot_runs_together(arms, cfg.out / "ablation_curves.png", f"ablation arms ({cfg.total_steps:,} steps each)")
    return result


def format_ablation(result: dict) -> str:
    from biomimic.analysis.assist_eval import table

    after = f", after each arm of {result['after']}" if result.get("after") else ""
    lines = [f"# AssistMimic ablation ({result['total_steps']:,} steps per arm{after})", ""]
    for arm, evaluation in result["arms"].items():
        lines += [f"## {arm}", "", table(evaluation), ""]
    return "\n".join(lines)
