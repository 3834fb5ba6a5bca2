"""The training run: a PPO loop over a task, writing a run folder (`biomimic.runs` has its
layout, lock and checkpoints).

`--resume` reloads the config and the newest complete checkpoint (networks, optimizer,
observation normalizer, step counter, random state) and continues; metrics logged after that
checkpoint are dropped so the curves have no duplicated steps, and a run killed before its
first checkpoint starts over from step 0. Environments restart from fresh reference-state resets.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import torch
from tqdm import tqdm

from biomimic import runs
from biomimic.errors import CheckpointError, ConfigError
from biomimic.faults import crash_point
from biomimic.learn.distributed import agree, init_world
from biomimic.learn.groups import PolicyGroup, saved_groups
from biomimic.learn.ppo import PPO, PPOConfig, Rollout
from biomimic.learn.stop_signal import TrainingStopped, stop_on_sigterm
from biomimic.learn.widen import widen_inputs
from biomimic.sim.threads import torch_threads
from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.interface import Episodes, VecTask
from biomimic.tasks.observations import checkpoint_layout, column_map
from biomimic.tasks.recipes import recipe_config
from biomimic.tasks.registry import make_task


@dataclass
class TrainConfig:
    task: ImitationConfig = field(default_factory=ImitationConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    runs_dir: str = "runs"
    run_name: str = ""
    """Folder name under runs_dir (default: <body>-<timestamp>)."""
    checkpoint_every: int = 10
    """Write a checkpoint every this many PPO iterations (and at the end)."""
    keep_every: int = 0
    """Also keep the first checkpoint past every this many steps for good (`kept_step_*.pt`; the
    periodic ones are rotated, three kept): candidates for `biomimic pick-checkpoint`. 0: none."""
    torch_threads: int = 0
    """PyTorch CPU threads for the PPO update (0: all cores). Rollouts run torch on one thread,
    beside the simulator's threads (see `sim/threads.py`)."""
    progress: bool = True
    init_from: str = ""
    """Start from the latest checkpoint of this run folder or shipped policy (policy, value,
    normalizer): fine-tuning, e.g. a rough-ground policy from a level-ground one. Action sizes must
    match; observation terms are matched by name, and terms the policy lacks start at zero weight."""
    frozen_agents: tuple[str, ...] = ()
    """Agents whose policy acts but is not trained (e.g. a partner held to its initial policy)."""
    terrain_curriculum: tuple[float, ...] = ()
    """Rough-terrain heights (m) trained in turn, each for an equal share of the steps; empty: the
    task's own terrain throughout."""


def load_run_config(run_dir: Path) -> TrainConfig:
    return runs.read_config(run_dir, TrainConfig)


class Trainer:
    """The PPO loop over one task, one policy group per agent. `resume_from`: a checkpoint of
    this run to go on from; without one the run starts at step 0 (and writes its config).
    `task`: a task to train on instead of the one `cfg.task` builds (any `VecTask`)."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, resume_from: dict | None = None, task: VecTask | None = None):
        check_train_config(cfg)
        given = cfg  # what config.json records (a rank's seed and thread share are not settings)
        self.world = init_world(cfg.task.device)
        if self.world.size > 1:  # each rank its own episodes, and its share of the machine's cores
            cores = os.cpu_count() or 1
            task_cfg = dataclasses.replace(
                cfg.task,
                seed=cfg.task.seed + self.world.rank,
                nthread=self.world.share(cfg.task.nthread or cores),
                device=self.world.device,
            )
            cfg = dataclasses.replace(cfg, task=task_cfg, torch_threads=self.world.share(cfg.torch_threads or cores))
        torch.set_num_threads(cfg.torch_threads or os.cpu_count() or 1)
        self.cfg = cfg
        self.run_dir = run_dir
        self.global_step = 0
        self.iteration = 0
        self.init_from_step: int | None = None
        state = resume_from
        if state is not None:
            self.global_step = state["global_step"]
        self.terrain_height = self._curriculum_height()
        self.task: VecTask = task if task is not None else make_task(self._task_config())
        unknown = [a for a in cfg.frozen_agents if a not in self.task.agents]
        if unknown:
            raise ConfigError(f"--frozen-agents names {unknown}; this task's agents are {list(self.task.agents)}")
        self.groups = {agent: self._new_group(agent) for agent in self.task.agents}
        if cfg.ppo.symmetry_coef > 0:
            from biomimic.tasks.symmetry import task_mirrors

            # terrains change, the layout does not
            self.groups[self.task.agent].ppo.set_mirrors(*task_mirrors(self.task))
        if cfg.init_from and state is None:
            for agent, ppo_state in self._initial_policies(cfg.init_from).items():
                self.groups[agent].ppo.load_state_dict(ppo_state)
        if state is not None:
            for agent, saved in saved_groups(state, self.task.agents).items():
                self.groups[agent].ppo.load_state_dict(saved["ppo"])
            self.global_step, self.iteration = state["global_step"], state["iteration"]
            self.init_from_step = state.get("init_from_step")
            runs.restore_rng_state(state["rng"])
            if self.world.size > 1:  # rank 0's saved stream: each rank draws its own noise from here on
                torch.manual_seed(cfg.task.seed * 1_000_003 + self.global_step)
        elif self.world.main:
            runs.write_config(run_dir, given)
        for group in self.groups.values():
            group.ppo.join(self.world)
        self.writer = None
        if self.world.main:
            runs.trim_metrics(run_dir, self.global_step)  # rows past the checkpoint would repeat
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(run_dir / "tb"), purge_step=self.global_step)

    def _new_group(self, agent: str) -> PolicyGroup:
        layout, act_dim = self.task.obs_layouts[agent], self.task.act_dims[agent]
        ppo = PPO(layout.size, act_dim, self.cfg.ppo, device=self.task.device)
        return PolicyGroup(agent, ppo, layout, act_dim, frozen=agent in self.cfg.frozen_agents)

    @property
    def ppo(self) -> PPO:
        """The learner of a one-agent task."""
        if len(self.groups) != 1:
            raise ConfigError(f"this task has agents {list(self.groups)}: pick one of trainer.groups")
        return next(iter(self.groups.values())).ppo

    def _initial_policies(self, run: str) -> dict[str, dict]:
        """Each agent's PPO state to fine-tune from: that run's own, or widened (by term name)
        where this task observes terms the run's policy did not (e.g. the gait phase)."""
        run = runs.resolve_run(run)
        start = runs.load_checkpoint(run)
        self.init_from_step = int(start["global_step"])  # where the start was (export's lineage)
        check_same_actions(run, self.cfg.task)
        out = {}
        for agent, saved in saved_groups(start, self.task.agents, share_one=True).items():
            group = self.groups[agent]
            if saved["act_dim"] != group.act_dim:
                got, want = saved["act_dim"], group.act_dim
                raise CheckpointError(f"{run}: its policy of {agent} gives {got} actions, this task takes {want}")
            old = checkpoint_layout(saved, group.layout)
            try:
                column_map(old, group.layout)
            except CheckpointError as exc:
                raise CheckpointError(f"{run}: {exc}") from None
            if old != group.layout:
                added = [n for n in group.layout.names if n not in old.names]
                print(f"init-from {run}: new inputs of {agent}: {', '.join(added) or '(reordered)'}, at zero weight")
                out[agent] = widen_inputs(saved["ppo"], old, group.layout)
            else:
                out[agent] = saved["ppo"]
        return out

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

    def _advance_curriculum(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Rebuild the task on the next terrain when its share of the steps begins."""
        height = self._curriculum_height()
        if height == self.terrain_height:
            return obs
        self.terrain_height = height
        self.task = make_task(self._task_config())
        return self.task.reset()

    def checkpoint_state(self) -> dict:
        return {
            "groups": {agent: group.state_dict() for agent, group in self.groups.items()},
            "global_step": self.global_step,
            "iteration": self.iteration,
            "rng": runs.rng_state(),
            **({"init_from_step": self.init_from_step} if self.init_from_step is not None else {}),
        }

    def checkpoint(self) -> Path | None:
        """The run's checkpoint (rank 0 writes it; the other ranks hold the same parameters)."""
        if not self.world.main:
            return None
        state, keep_every = self.checkpoint_state(), self.cfg.keep_every
        return runs.save_checkpoint(self.run_dir, state, self.global_step, keep_every=keep_every)

    def _collect(self, obs: dict[str, torch.Tensor], stats: dict):
        """A rollout of `rollout_steps` from `obs`: one `Rollout` per agent, the next observation
        and each agent's value of it. Values are computed once over the whole rollout, after it;
        statistics stay tensors until the iteration's log."""
        cfg = self.cfg.ppo
        keys = ("obs", "actions", "logprobs", "rewards", "dones")
        buf = {agent: {k: [] for k in keys} for agent in self.groups}
        raw_obs = {agent: [] for agent in self.groups}
        finals = {agent: [] for agent in self.groups}  # (step, truncated, normalized final obs)
        with torch_threads(1):  # small tensors beside the physics threads (sim/threads.py)
            for t in range(cfg.rollout_steps):
                actions, acted = {}, {}
                for agent, group in self.groups.items():
                    acted[agent] = group.ppo.act(obs[agent])
                    actions[agent] = acted[agent][1]
                    raw_obs[agent].append(obs[agent])
                result = self.task.step(actions)
                done = result.terminated | result.truncated
                # The one read of a step's outcome on the host: whether to observe the truncated
                # episodes' last states for their bootstrap value (rare: most steps need not).
                bootstrap = result.final_obs is not None and bool(result.truncated.any())
                for agent, group in self.groups.items():
                    nobs, action, logp = acted[agent]
                    group.ppo.end_episodes(done)
                    if bootstrap:
                        finals[agent].append((t, result.truncated, group.ppo.normalize(result.final_obs[agent])))
                    for k, v in zip(keys, (nobs, action, logp, result.reward[agent], done.float()), strict=True):
                        buf[agent][k].append(v)
                obs = result.obs
                stats["episodes"].append(result.episodes)
                stats["unstable"] = stats["unstable"] + result.unstable
                for k, v in result.metrics.items():
                    stats["metrics"][k] = stats["metrics"].get(k, 0.0) + v.nanmean()
                for k, v in result.terms.items():
                    stats[f"reward_{k}"] = stats.get(f"reward_{k}", 0.0) + v
        rollouts, last_values = {}, {}
        for agent, group in self.groups.items():
            data = {k: torch.stack(v) for k, v in buf[agent].items()}
            data["values"] = group.ppo.normalized_value(data["obs"])
            for t, truncated, final in finals[agent]:  # an episode did not fail: bootstrap from the value it had left
                data["rewards"][t] += cfg.gamma * truncated * group.ppo.normalized_value(final)
            if cfg.normalize_obs and not group.frozen:
                group.ppo.normalizer.update(torch.cat(raw_obs[agent]), self.world)
            rollouts[agent] = Rollout(**data)
            last_values[agent] = group.ppo.value(obs[agent])
        return rollouts, obs, last_values

    def iterate(self, obs: dict[str, torch.Tensor]):
        """One PPO iteration: a rollout from `obs`, then an update of every group that is not
        frozen. Returns the next observation, the rollout's statistics, the losses, the
        rollouts and (collect, total) seconds."""
        t0 = time.perf_counter()
        zero = torch.zeros((), device=self.task.device)
        stats = {"episodes": [], "unstable": zero, "metrics": {}}
        for group in self.groups.values():
            group.ppo.set_progress(self.global_step / self.cfg.ppo.total_steps)
        rollouts, obs, last_values = self._collect(obs, stats)
        crash_point("collected")
        t1 = time.perf_counter()
        losses = {}
        for agent, group in self.groups.items():
            if group.frozen:
                continue
            update = group.ppo.update(rollouts[agent], last_values[agent])
            prefix = "" if len(self.groups) == 1 else f"{agent}/"
            losses.update({prefix + k: v for k, v in update.items()})
        return obs, stats, losses, rollouts, (t1 - t0, time.perf_counter() - t0)

    def train(self) -> Path:
        cfg = self.cfg
        steps_per_iter = cfg.ppo.rollout_steps * self.task.num_envs * self.world.size  # every rank's
        obs = self.task.reset()
        bar = tqdm(
            total=cfg.ppo.total_steps,
            initial=self.global_step,
            unit="step",
            disable=not (cfg.progress and self.world.main),
            dynamic_ncols=True,
            desc=self.run_dir.name,
        )
        # One process only: ranks stopping at different iterations would leave the others waiting.
        with stop_on_sigterm(enabled=self.world.size == 1) as stop:
            while self.global_step < cfg.ppo.total_steps:
                obs = self._advance_curriculum(obs)
                obs, stats, losses, rollouts, (collect_s, total_s) = self.iterate(obs)
                self.global_step += steps_per_iter
                self.iteration += 1
                row = self._metrics(stats, losses, rollouts, steps_per_iter, collect_s, total_s)
                self._log(row)
                bar.update(steps_per_iter)
                bar.set_postfix(
                    sps=f"{row['sps']:.0f}", ret=f"{row['episode_return']:.1f}", len=f"{row['episode_length']:.0f}"
                )
                due = self.iteration % cfg.checkpoint_every == 0 or self.global_step >= cfg.ppo.total_steps
                if due or stop.requested:
                    self.checkpoint()
                    crash_point("checkpointed")
                if stop.requested:
                    bar.close()
                    raise TrainingStopped(
                        f"{self.run_dir} stopped by SIGTERM at step {self.global_step:,}, its checkpoint written; "
                        f"--resume {self.run_dir} goes on"
                    )
        bar.close()
        if self.writer is not None:
            self.writer.close()
        return self.run_dir

    def _metrics(self, stats, losses, rollouts, steps, collect_s, total_s) -> dict:
        T = self.cfg.ppo.rollout_steps
        per_step = [e.ended() for e in stats["episodes"]]  # read back here, at the log, not in the step
        ended = {k: torch.cat([e[k] for e in per_step]).float() for k in Episodes.FIELDS}
        mean = lambda x: float(x.mean()) if len(x) else float("nan")  # noqa: E731
        first = self.task.agents[0]
        row = {
            "step": self.global_step,
            "iteration": self.iteration,
            "episode_return": mean(ended["returns"]),
            "episode_length": mean(ended["lengths"]),
            "success_rate": mean(ended["success"]),
            "episodes": len(ended["lengths"]),
            "step_reward": rollouts[first].rewards.mean().item(),
            **{k: float(v) / T for k, v in stats["metrics"].items()},  # tracking errors, activation
            "unstable_resets": int(stats["unstable"]),
            "sps": steps / total_s,
            "collect_sps": steps / collect_s,
        }
        for agent in self.task.agents[1:]:
            row[f"step_reward_{agent}"] = rollouts[agent].rewards.mean().item()
        row.update({k: float(v) / T for k, v in stats.items() if k.startswith("reward_")})
        row.update(losses)
        return row

    def _log(self, row: dict) -> None:
        """Rank 0's episodes and losses (the others' are alike and not written)."""
        if not self.world.main:
            return
        for key, value in row.items():
            if key not in ("step", "iteration"):
                self.writer.add_scalar(key, value, self.global_step)
        runs.append_metrics(self.run_dir, row)
        crash_point("metrics_row")


def check_train_config(cfg: TrainConfig) -> None:
    """Settings that cannot train, named before anything is built."""
    positive = {
        "--task.num-envs": cfg.task.num_envs,
        "--ppo.total-steps": cfg.ppo.total_steps,
        "--ppo.rollout-steps": cfg.ppo.rollout_steps,
        "--ppo.epochs": cfg.ppo.epochs,
        "--ppo.minibatches": cfg.ppo.minibatches,
        "--checkpoint-every": cfg.checkpoint_every,
        "--task.max-episode-steps": cfg.task.max_episode_steps,
    }
    for flag, value in positive.items():
        if value < 1:
            raise ConfigError(f"{flag} must be at least 1, got {value}")
    if cfg.keep_every < 0:
        raise ConfigError(f"--keep-every must be 0 (none kept) or a number of steps, got {cfg.keep_every}")
    if cfg.ppo.minibatches > cfg.ppo.rollout_steps * cfg.task.num_envs:
        raise ConfigError(
            f"--ppo.minibatches {cfg.ppo.minibatches} is more than the {cfg.ppo.rollout_steps * cfg.task.num_envs} "
            "steps of a rollout (--ppo.rollout-steps x --task.num-envs)"
        )
    if cfg.torch_threads < 0 or cfg.task.nthread < 0:
        raise ConfigError("--torch-threads and --task.nthread must be >= 0 (0: all cores)")


def default_run_name(cfg: TrainConfig) -> str:
    return f"{cfg.task.body}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def check_same_actions(run: Path, task) -> None:
    """A policy's actions mean what its run's `action_mode` made them mean (runs before the
    setting: 'absolute'); fine-tuned under another, it would start from nonsense."""
    path = run / runs.CONFIG
    given = json.loads(path.read_text()).get("task", {}) if path.is_file() else {}
    theirs = (given.get("action_mode", "absolute"), given.get("action_scale", 0.5))
    ours = (task.action_mode, task.action_scale)
    if theirs[0] != ours[0] or (ours[0] == "reference" and theirs[1] != ours[1]):
        raise ConfigError(
            f"{run}: its policy acts with action_mode {theirs[0]!r} (scale {theirs[1]}), this task with "
            f"{ours[0]!r} (scale {ours[1]}): set --task.action-mode and --task.action-scale as that run did"
        )


def train(cfg: TrainConfig) -> Path:
    """A new run. A folder that holds a complete checkpoint is refused (resume it instead); one
    killed before its first checkpoint is started over. Under `torchrun` every rank trains and
    rank 0 writes (`learn/distributed.py`)."""
    cfg = dataclasses.replace(cfg, task=recipe_config(cfg.task))  # what config.json records: the recipe's own class
    check_train_config(cfg)
    if cfg.init_from:  # a bad starting policy fails before a folder is made or a task built
        runs.load_checkpoint(runs.resolve_run(cfg.init_from))
        check_same_actions(runs.resolve_run(cfg.init_from), cfg.task)
    world = init_world(cfg.task.device)
    run_dir = Path(cfg.runs_dir) / agree(cfg.run_name or default_run_name(cfg), world)
    crash_point("start")
    with runs.RunLock(run_dir) if world.main else contextlib.nullcontext():
        crash_point("locked")
        if runs.has_checkpoint(run_dir):  # every rank reads the same folder: the same answer
            raise CheckpointError(f"{run_dir} already holds a run; use --resume {run_dir} or another --run-name")
        if world.main:
            _say(f"run folder: {run_dir}; building the {cfg.task.body} task with {cfg.task.num_envs} environments ...")
        return Trainer(cfg, run_dir).train()


def resume(run_dir: Path, total_steps: int | None = None) -> Path:
    """Go on from the newest complete checkpoint (from step 0 when the run was killed before
    its first one)."""
    run_dir = Path(run_dir)
    cfg = load_run_config(run_dir)
    if total_steps is not None:
        cfg.ppo.total_steps = total_steps
    crash_point("start")
    world = init_world(cfg.task.device)
    with runs.RunLock(run_dir) if world.main else contextlib.nullcontext():
        crash_point("locked")
        state = runs.newest_checkpoint(run_dir)
        step = state["global_step"] if state is not None else 0
        if total_steps is not None and world.main:  # config.json says what the run now trains to
            runs.write_config(run_dir, cfg)
        if world.main:
            where = f"step {step:,}" if state is not None else "step 0 (no complete checkpoint yet)"
            _say(f"resuming {run_dir} from {where}; building the {cfg.task.body} task ...")
        return Trainer(cfg, run_dir, resume_from=state).train()
