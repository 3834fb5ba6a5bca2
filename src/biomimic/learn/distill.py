"""A generalist distilled from specialists by DAgger (Ross et al. 2011; AssistMimic's last step):
specialist runs, each trained on a few clips, teach one student policy per agent over all of
them. The student acts (the teachers' actions are executed instead with a probability beta that
decays to 0), every visited state is labelled with the action of the specialist for that
environment's clip, and the student's mean action is regressed onto the labels.

The student is written as a regular run folder (config.json of a `TrainConfig`, checkpoints
with one policy group per agent), so `biomimic eval`, `render` and `--init-from` take it."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tqdm import tqdm

from biomimic import runs
from biomimic.errors import ConfigError
from biomimic.learn.groups import load_groups
from biomimic.learn.ppo import PPO, PPOConfig
from biomimic.learn.train import TrainConfig, load_run_config
from biomimic.motion.library import load_motions
from biomimic.sim.threads import torch_threads
from biomimic.tasks.assist import load_pairs
from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.recipes import AssistConfig
from biomimic.tasks.registry import make_task


@dataclass
class DistillConfig:
    teachers: tuple[str, ...] = ()
    """The specialist runs; each environment's teacher is the one trained on its clip."""
    task: ImitationConfig = field(default_factory=AssistConfig)
    """The student's task, on every clip the teachers cover (e.g. a folder of pair motions)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """The student's network (width, blocks) and learning rate."""
    iterations: int = 100
    rollout_steps: int = 32
    epochs: int = 4
    minibatches: int = 4
    beta_iterations: float = 0.3
    """The teachers' share of executed actions falls from 1 to 0 over this fraction of the
    iterations (then the student acts alone: plain DAgger)."""
    checkpoint_every: int = 10
    runs_dir: str = "runs"
    run_name: str = "generalist"
    seed: int = 0
    progress: bool = True


def _teachers(cfg: DistillConfig, task) -> tuple[dict[str, list[PPO]], torch.Tensor]:
    """Each agent's teacher policies, and the teacher of each of the student task's clips."""
    owner: dict[str, int] = {}
    policies: dict[str, list[PPO]] = {agent: [] for agent in task.agents}
    for k, run in enumerate(cfg.teachers):
        run_dir = runs.resolve_run(run)
        teacher_cfg = load_run_config(run_dir)
        groups = load_groups(runs.load_checkpoint(run_dir), task, teacher_cfg.ppo, str(run_dir))
        for agent in task.agents:
            policies[agent].append(groups[agent])
        for name in _clip_names(teacher_cfg.task):
            owner.setdefault(name, k)
    missing = [c for c in task.clip_names if c not in owner]
    if missing:
        raise ConfigError(f"no teacher was trained on the clips {missing}; teachers: {list(cfg.teachers)}")
    return policies, torch.as_tensor([owner[c] for c in task.clip_names], device=task.device)


def distill(cfg: DistillConfig) -> Path:
    if not cfg.teachers:
        raise ConfigError("--teachers names the specialist runs to distil")
    run_dir = Path(cfg.runs_dir) / cfg.run_name
    if runs.has_checkpoint(run_dir):
        raise ConfigError(f"{run_dir} already holds a run; pick another --run-name")
    torch.manual_seed(cfg.seed)
    task = make_task(cfg.task)
    teachers, teacher_of_clip = _teachers(cfg, task)
    students = {a: PPO(task.obs_layouts[a].size, task.act_dims[a], cfg.ppo, device=task.device) for a in task.agents}
    train_cfg = TrainConfig(task=task.cfg, ppo=cfg.ppo, runs_dir=cfg.runs_dir, run_name=cfg.run_name, progress=False)
    with runs.RunLock(run_dir):
        runs.write_config(run_dir, train_cfg)
        _loop(cfg, task, teachers, teacher_of_clip, students, run_dir)
    return run_dir


def _loop(cfg, task, teachers, teacher_of_clip, students, run_dir) -> None:
    n, gen = task.num_envs, torch.Generator(device=task.device).manual_seed(cfg.seed)
    obs, step = task.reset(), 0
    for it in tqdm(range(1, cfg.iterations + 1), desc="distil", disable=not cfg.progress):
        t0 = time.perf_counter()
        beta = max(0.0, 1.0 - (it - 1) / max(1e-9, cfg.beta_iterations * cfg.iterations))
        seen = {a: [] for a in task.agents}
        labels = {a: [] for a in task.agents}
        ended, succeeded = 0, 0
        with torch.no_grad(), torch_threads(1):
            for _ in range(cfg.rollout_steps):
                actions = {}
                teacher = teacher_of_clip[task.clip]
                for agent, student in students.items():
                    every = torch.stack([t.act_deterministic(obs[agent]) for t in teachers[agent]])  # (K, N, act)
                    label = every[teacher, torch.arange(n, device=task.device)]
                    mine = student.act_deterministic(obs[agent])
                    executed = torch.rand(n, generator=gen, device=task.device) < beta
                    actions[agent] = torch.where(executed.unsqueeze(1), label, mine)
                    seen[agent].append(obs[agent])
                    labels[agent].append(label)
                result = task.step(actions)
                obs = result.obs
                episodes = result.episodes.ended()
                ended += len(episodes["success"])
                succeeded += int(episodes["success"].sum())
        losses = {a: _fit(cfg, students[a], torch.cat(seen[a]), torch.cat(labels[a]), gen) for a in task.agents}
        step += cfg.rollout_steps * n
        row = {
            "step": step,
            "iteration": it,
            "beta": beta,
            "episodes": ended,
            "success_rate": succeeded / ended if ended else float("nan"),
            **{f"imitation_loss_{a}": v for a, v in losses.items()},
            "sps": cfg.rollout_steps * n / (time.perf_counter() - t0),
        }
        runs.append_metrics(run_dir, row)
        if it % cfg.checkpoint_every == 0 or it == cfg.iterations:
            state = {"groups": {a: _group_state(task, a, s) for a, s in students.items()}, "global_step": step,
                     "iteration": it, "rng": runs.rng_state()}  # fmt: skip
            runs.save_checkpoint(run_dir, state, step)


def _fit(cfg: DistillConfig, student: PPO, obs: torch.Tensor, labels: torch.Tensor, gen: torch.Generator) -> float:
    """Regress the student's mean action onto the teachers' (a few epochs of minibatches); the
    mean squared error over the last epoch."""
    student.normalizer.update(obs)
    nobs = student.normalize(obs)
    size = max(1, len(obs) // cfg.minibatches)
    for _ in range(cfg.epochs):
        order, losses = torch.randperm(len(obs), generator=gen, device=obs.device), []
        for start in range(0, len(obs), size):
            rows = order[start : start + size]
            loss = (student.agent.act_deterministic(nobs[rows]) - labels[rows]).square().mean()
            student.optimizer.zero_grad()
            loss.backward()
            student.optimizer.step()
            losses.append(loss.detach())
    return float(torch.stack(losses).mean())


def _group_state(task, agent: str, student: PPO) -> dict:
    layout = task.obs_layouts[agent]
    return {"ppo": student.state_dict(), "obs_layout": layout.to_json(), "obs_dim": layout.size,
            "act_dim": task.act_dims[agent]}  # fmt: skip


def _clip_names(task_cfg: ImitationConfig) -> list[str]:
    """The clips a run was trained on, as its task names them."""
    if isinstance(task_cfg, AssistConfig):
        return [p.metadata.get("name") or f"pair{i}" for i, p in enumerate(load_pairs(task_cfg.motion))]
    motions = load_motions(task_cfg.motion, task_cfg.body, task_cfg.split)
    return [m.metadata.get("name") or f"clip{i}" for i, m in enumerate(motions)]
