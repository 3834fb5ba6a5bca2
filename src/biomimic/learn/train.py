"""The training run: a folder with the resolved config, TensorBoard logs, metrics and checkpoints.

Layout of `runs/<name>/`:
    config.json        the full resolved TrainConfig
    metrics.csv        one row per PPO iteration (also in TensorBoard under tb/)
    tb/                TensorBoard event files
    checkpoints/       step_<n>.pt (last few) and latest.pt, written atomically
`--resume` reloads config and latest checkpoint (networks, optimizer, observation normalizer,
step counter, random state) and continues; metrics logged after that checkpoint are dropped so
the curves have no duplicated steps. Environments restart from fresh reference-state resets.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import time
import typing
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import torch
from tqdm import tqdm

from biomimic.errors import CheckpointError
from biomimic.learn.checkpoint import load_checkpoint, restore_rng_state, rng_state, save_checkpoint, widen_inputs
from biomimic.learn.ppo import PPO, PPOConfig, Rollout
from biomimic.tasks.imitation import ImitationConfig, ImitationTask, make_task


@dataclass
class TrainConfig:
    task: ImitationConfig = field(default_factory=ImitationConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    runs_dir: str = "runs"
    run_name: str = ""
    """Folder name under runs_dir (default: <body>-<timestamp>)."""
    checkpoint_every: int = 10
    """Write a checkpoint every this many PPO iterations (and at the end)."""
    torch_threads: int = 0
    """PyTorch CPU threads (0: all cores). Physics and networks take turns, so both can use every core."""
    progress: bool = True
    init_from: str = ""
    """Start from the latest checkpoint of this run folder or shipped policy (policy, value,
    normalizer): fine-tuning, e.g. a rough-ground policy from a level-ground one. Action sizes must
    match; observations too, or this task must append inputs to that run's (`extends_obs_of`)."""
    terrain_curriculum: tuple[float, ...] = ()
    """Rough-terrain heights (m) trained in turn, each for an equal share of the steps; empty: the
    task's own terrain throughout."""


def config_from_dict(cls, data: dict):
    """Rebuild a (nested) dataclass config from its `asdict` form, e.g. a run's config.json."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value, hint = data[f.name], hints[f.name]
        if dataclasses.is_dataclass(hint):
            value = config_from_dict(hint, value)
        elif typing.get_origin(hint) is tuple:
            value = tuple(value)
        kwargs[f.name] = value
    return cls(**kwargs)


def load_run_config(run_dir: Path) -> TrainConfig:
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise CheckpointError(f"{run_dir}: not a run folder (no config.json)")
    return config_from_dict(TrainConfig, json.loads(path.read_text()))


def _write_config(run_dir: Path, cfg: TrainConfig) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=2))


def _trim_metrics(path: Path, max_step: int) -> None:
    """Keep the rows up to the checkpoint being resumed (a kill can also leave a torn last row),
    rewriting the file atomically."""
    if not path.is_file():
        return
    with path.open() as f:
        reader = csv.DictReader(f)
        fields = reader.fieldnames or []
        rows = [r for r in reader if None not in r.values() and r.get("step", "").isdigit()]
    kept = [r for r in rows if int(r["step"]) <= max_step]
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(kept)
    os.replace(tmp, path)


class Trainer:
    def __init__(self, cfg: TrainConfig, run_dir: Path, resume: bool = False):
        torch.set_num_threads(cfg.torch_threads or os.cpu_count() or 1)
        self.cfg = cfg
        self.run_dir = run_dir
        self.global_step = 0
        self.iteration = 0
        if resume:
            state = load_checkpoint(run_dir)
            self.global_step = state["global_step"]
        self.terrain_height = self._curriculum_height()
        self.task: ImitationTask = make_task(self._task_config())
        self.ppo = PPO(self.task.obs_dim, self.task.act_dim, cfg.ppo)
        if cfg.ppo.symmetry_coef > 0:
            from biomimic.tasks.symmetry import task_mirrors

            self.ppo.set_mirrors(*task_mirrors(self.task))  # terrains change, the layout does not
        if cfg.init_from and not resume:
            self.ppo.load_state_dict(self._initial_policy(cfg.init_from))
        if resume:
            self.ppo.load_state_dict(state["ppo"])
            self.global_step, self.iteration = state["global_step"], state["iteration"]
            restore_rng_state(state["rng"])
            _trim_metrics(run_dir / "metrics.csv", self.global_step)
        else:
            _write_config(run_dir, cfg)
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(run_dir / "tb"), purge_step=self.global_step if resume else None)

    def _initial_policy(self, run: str) -> dict:
        """The PPO state to fine-tune from: the run's own, or widened when this task appends
        inputs (e.g. the gait phase) to the observation that run was trained on."""
        from biomimic.policies import resolve_policy

        run = resolve_policy(run)
        start = load_checkpoint(run)
        obs_dim, act_dim = self.task.obs_dim, self.task.act_dim
        if start["act_dim"] != act_dim or start["obs_dim"] not in (obs_dim, self.task.extends_obs_of):
            raise CheckpointError(
                f"{run}: its policy takes {start['obs_dim']} observations / {start['act_dim']} actions, "
                f"this task has {obs_dim} / {act_dim}"
            )
        if start["obs_dim"] < obs_dim:
            print(f"init-from {run}: {obs_dim - start['obs_dim']} new inputs start with zero weight")
            return widen_inputs(start["ppo"], obs_dim)
        return start["ppo"]

    def _curriculum_height(self) -> float | None:
        stages = self.cfg.terrain_curriculum
        if not stages:
            return None
        k = min(len(stages) - 1, int(len(stages) * self.global_step / max(1, self.cfg.ppo.total_steps)))
        return float(stages[k])

    def _task_config(self):
        if self.terrain_height is None:
            return self.cfg.task
        return dataclasses.replace(self.cfg.task, terrain="rough", terrain_height=self.terrain_height)

    def _advance_curriculum(self, obs: torch.Tensor) -> torch.Tensor:
        """Rebuild the task on the next terrain when its share of the steps begins."""
        height = self._curriculum_height()
        if height == self.terrain_height:
            return obs
        self.terrain_height = height
        self.task = make_task(self._task_config())
        return self.task.reset()

    def checkpoint_state(self) -> dict:
        return {
            "ppo": self.ppo.state_dict(),
            "global_step": self.global_step,
            "iteration": self.iteration,
            "rng": rng_state(),
            "obs_dim": self.task.obs_dim,
            "act_dim": self.task.act_dim,
        }

    def checkpoint(self) -> Path:
        return save_checkpoint(self.run_dir, self.checkpoint_state(), self.global_step)

    def _collect(self, obs: torch.Tensor, stats: dict) -> tuple[Rollout, torch.Tensor, torch.Tensor]:
        T = self.cfg.ppo.rollout_steps
        buf = {k: [] for k in ("obs", "actions", "logprobs", "values", "rewards", "dones")}
        raw_obs = []
        for _ in range(T):
            nobs, action, logp, value = self.ppo.act(obs)
            raw_obs.append(obs)
            obs, reward, terminated, truncated, info = self.task.step(action)
            self.ppo.end_episodes(terminated | truncated)
            if truncated.any():  # the episode did not fail: bootstrap from the value it had left
                reward = reward + self.cfg.ppo.gamma * truncated * self.ppo.value(info["final_obs"])
            for k, v in (
                ("obs", nobs),
                ("actions", action),
                ("logprobs", logp),
                ("values", value),
                ("rewards", reward),
                ("dones", (terminated | truncated).float()),
            ):
                buf[k].append(v)
            stats["returns"] += info["episode_return"].tolist()
            stats["lengths"] += info["episode_length"].tolist()
            stats["success"] += info["episode_success"].float().tolist()
            stats["unstable"] += info["unstable"]
            stats["joint_error_deg"] += info["metrics"]["joint_error_deg"].nanmean().item()
            stats["site_error_cm"] += info["metrics"]["site_error_cm"].nanmean().item()
            for k, v in info["terms"].items():
                stats[f"reward_{k}"] = stats.get(f"reward_{k}", 0.0) + v.item()
        if self.cfg.ppo.normalize_obs:
            self.ppo.normalizer.update(torch.cat(raw_obs))
        rollout = Rollout(**{k: torch.stack(v) for k, v in buf.items()})
        return rollout, obs, self.ppo.value(obs)

    def iterate(self, obs: torch.Tensor):
        """One PPO iteration: a rollout from `obs`, then an update. Returns the next observation,
        the rollout's episode statistics, the losses, the rollout and (collect, total) seconds."""
        t0 = time.perf_counter()
        stats = {
            "returns": [],
            "lengths": [],
            "success": [],
            "unstable": 0,
            "joint_error_deg": 0.0,
            "site_error_cm": 0.0,
        }
        self.ppo.set_progress(self.global_step / self.cfg.ppo.total_steps)
        rollout, obs, last_value = self._collect(obs, stats)
        t1 = time.perf_counter()
        losses = self.ppo.update(rollout, last_value)
        return obs, stats, losses, rollout, (t1 - t0, time.perf_counter() - t0)

    def train(self) -> Path:
        cfg = self.cfg
        steps_per_iter = cfg.ppo.rollout_steps * self.task.num_envs
        obs = self.task.reset()
        metrics_path = self.run_dir / "metrics.csv"
        bar = tqdm(
            total=cfg.ppo.total_steps,
            initial=self.global_step,
            unit="step",
            disable=not cfg.progress,
            dynamic_ncols=True,
            desc=self.run_dir.name,
        )
        while self.global_step < cfg.ppo.total_steps:
            obs = self._advance_curriculum(obs)
            obs, stats, losses, rollout, (collect_s, total_s) = self.iterate(obs)
            self.global_step += steps_per_iter
            self.iteration += 1
            row = self._metrics(stats, losses, rollout, steps_per_iter, collect_s, total_s)
            self._log(row, metrics_path)
            bar.update(steps_per_iter)
            bar.set_postfix(
                sps=f"{row['sps']:.0f}", ret=f"{row['episode_return']:.1f}", len=f"{row['episode_length']:.0f}"
            )
            if self.iteration % cfg.checkpoint_every == 0 or self.global_step >= cfg.ppo.total_steps:
                self.checkpoint()
        bar.close()
        self.writer.close()
        return self.run_dir

    def _metrics(self, stats, losses, rollout, steps, collect_s, total_s) -> dict:
        T = self.cfg.ppo.rollout_steps
        mean = lambda xs: float(sum(xs) / len(xs)) if xs else float("nan")  # noqa: E731
        row = {
            "step": self.global_step,
            "iteration": self.iteration,
            "episode_return": mean(stats["returns"]),
            "episode_length": mean(stats["lengths"]),
            "success_rate": mean(stats["success"]),
            "episodes": len(stats["lengths"]),
            "step_reward": rollout.rewards.mean().item(),
            "joint_error_deg": stats["joint_error_deg"] / T,
            "site_error_cm": stats["site_error_cm"] / T,
            "unstable_resets": stats["unstable"],
            "sps": steps / total_s,
            "collect_sps": steps / collect_s,
        }
        row.update({k: v / T for k, v in stats.items() if k.startswith("reward_")})
        row.update(losses)
        return row

    def _log(self, row: dict, path: Path) -> None:
        for key, value in row.items():
            if key not in ("step", "iteration"):
                self.writer.add_scalar(key, value, self.global_step)
        new = not path.is_file()
        with path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(row.keys()))
            if new:
                writer.writeheader()
            writer.writerow(row)


def default_run_name(cfg: TrainConfig) -> str:
    return f"{cfg.task.body}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def train(cfg: TrainConfig) -> Path:
    run_dir = Path(cfg.runs_dir) / (cfg.run_name or default_run_name(cfg))
    if (run_dir / "checkpoints").exists():
        raise CheckpointError(f"{run_dir} already holds a run; use --resume {run_dir} or another --run-name")
    return Trainer(cfg, run_dir).train()


def resume(run_dir: Path, total_steps: int | None = None) -> Path:
    cfg = load_run_config(run_dir)
    if total_steps is not None:
        cfg.ppo.total_steps = total_steps
    return Trainer(cfg, Path(run_dir), resume=True).train()
