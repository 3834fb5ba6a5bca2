"""Throughput benchmark: raw MuJoCo batched stepping vs the BioMimic environment vs training.

All three are measured in the same process, one after another, on the same body and batch
size, so their ratios compare like with like on whatever machine runs it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np
import torch

from biomimic.bodies import load_body
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig, Trainer
from biomimic.motion.library import BUNDLED
from biomimic.tasks.imitation import ImitationConfig, make_task


@dataclass
class BenchConfig:
    bodies: tuple[str, ...] = ("legs22", "myolegs", "myofullbody")
    batch_sizes: tuple[int, ...] = (16, 64, 128)
    seconds: float = 5.0
    """Measuring time per figure (after a warm-up)."""
    nthread: int = 0
    train: bool = True
    """Also measure training throughput (collection + PPO updates)."""
    out: str = ""
    """Optional CSV path for the results."""


def _time_loop(fn, seconds: float, warmup: int = 3) -> tuple[int, float]:
    for _ in range(warmup):
        fn()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        fn()
        n += 1
    return n, time.perf_counter() - start


def raw_mujoco(body_name: str, num_envs: int, seconds: float, nthread: int) -> float:
    body = load_body(body_name)
    batch = mujoco.batch.Batch(body.model, num_envs, nthread=nthread, persistent=True)
    ctrl = batch.bind("ctrl")
    batch.reset()
    rng = np.random.default_rng(0)

    def step():
        ctrl[:] = rng.random(ctrl.shape)
        batch.step(nstep=body.control_substeps)

    n, dt = _time_loop(step, seconds)
    return n * num_envs / dt


def environment(body_name: str, num_envs: int, seconds: float, nthread: int) -> float:
    task = make_task(ImitationConfig(body=body_name, num_envs=num_envs, nthread=nthread))
    task.reset()
    gen = torch.Generator().manual_seed(0)
    n, dt = _time_loop(lambda: task.step(torch.rand(num_envs, task.act_dim, generator=gen) * 2 - 1), seconds)
    return n * num_envs / dt


def training(body_name: str, num_envs: int, seconds: float, nthread: int, tmp: Path) -> float:
    cfg = TrainConfig(task=ImitationConfig(body=body_name, num_envs=num_envs, nthread=nthread),
                      ppo=PPOConfig(total_steps=10**12), runs_dir=str(tmp), run_name=f"{body_name}-{num_envs}",
                      progress=False, checkpoint_every=10**9)
    trainer = Trainer(cfg, tmp / cfg.run_name)
    obs = trainer.task.reset()
    state = {"obs": obs}

    def iteration():
        stats = {"returns": [], "lengths": [], "success": [], "unstable": 0, "joint_error_deg": 0.0,
                 "site_error_cm": 0.0}
        rollout, state["obs"], last_value = trainer._collect(state["obs"], stats)
        trainer.ppo.update(rollout, last_value)

    n, dt = _time_loop(iteration, seconds, warmup=1)
    trainer.writer.close()
    return n * cfg.ppo.rollout_steps * num_envs / dt


def run_benchmark(cfg: BenchConfig) -> list[dict]:
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for body in cfg.bodies:
            for n in cfg.batch_sizes:
                raw = raw_mujoco(body, n, cfg.seconds, cfg.nthread)
                row = {"body": body, "num_envs": n, "raw_steps_per_s": raw}
                if body in BUNDLED:
                    env = environment(body, n, cfg.seconds, cfg.nthread)
                    row.update(env_steps_per_s=env, env_ratio=env / raw)
                    if cfg.train:
                        tr = training(body, n, cfg.seconds * 2, cfg.nthread, Path(tmp))
                        row.update(train_steps_per_s=tr, train_ratio=tr / raw)
                rows.append(row)
                print(format_row(row), flush=True)
    return rows


def format_row(row: dict) -> str:
    text = f"{row['body']:12s} envs={row['num_envs']:4d}  raw {row['raw_steps_per_s']:8.0f} steps/s"
    if "env_steps_per_s" in row:
        text += f"  env {row['env_steps_per_s']:8.0f} ({row['env_ratio']:.2f} of raw)"
    if "train_steps_per_s" in row:
        text += f"  train {row['train_steps_per_s']:8.0f} ({row['train_ratio']:.2f} of raw)"
    return text
