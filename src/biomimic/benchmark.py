"""Throughput benchmark: raw MuJoCo batched stepping vs the BioMimic environment vs training.

All three are measured in the same process, one after another, on the same body and batch
size, so their ratios compare like with like on whatever machine runs it. With
`--backend mujoco_warp` the raw figure is MuJoCo Warp's own batched step of the same model on
the same device (the environment and the training then run on that backend).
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
from biomimic.sim.factory import Backend, SolverConfig, check_device
from biomimic.sim.threads import torch_threads
from biomimic.tasks.assist import load_pairs, pair_scene
from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.recipes import AssistConfig
from biomimic.tasks.registry import make_task


@dataclass
class BenchConfig:
    bodies: tuple[str, ...] = ("legs22", "myolegs", "myofullbody", "bimanual")
    """Bodies without a bundled motion (bimanual) get the raw MuJoCo figure only; 'pair' is the
    assistive pair (two humanoids and the seat of the help-up clip, `tasks/assist.py`)."""
    batch_sizes: tuple[int, ...] = (16, 64, 128)
    seconds: float = 12.0
    """Measuring time per figure, split over `rounds` alternating rounds."""
    rounds: int = 8
    nthread: int = 0
    train: bool = True
    """Also measure training throughput (collection + PPO updates)."""
    backend: Backend = "mujoco_cpu"
    """Simulator backend of all three figures (`mujoco_warp`: `biomimic[gpu]`)."""
    device: str = "cpu"
    """Torch (and Warp) device: 'cuda' for MuJoCo Warp on a GPU."""
    solver: SolverConfig = field(default_factory=SolverConfig)
    out: str = ""
    """Optional CSV path for the results."""


def _rate(fn, seconds: float, items_per_call: int) -> float:
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        fn()
        n += 1
    return n * items_per_call / (time.perf_counter() - start)


PAIR = "pair"


def _task_config(body_name: str, num_envs: int, cfg: BenchConfig) -> ImitationConfig:
    kind = AssistConfig if body_name == PAIR else ImitationConfig
    extra = {} if body_name == PAIR else {"body": body_name}
    return kind(num_envs=num_envs, nthread=cfg.nthread, backend=cfg.backend, device=cfg.device, solver=cfg.solver,
                **extra)  # fmt: skip


def _bench_model(body_name: str, solver: SolverConfig) -> tuple[mujoco.MjModel, int]:
    if body_name == PAIR:
        scene = pair_scene(load_pairs("help_up"))
        return solver.apply(scene.model), scene.control_substeps
    body = load_body(body_name)
    return solver.apply(body.model), body.control_substeps


class _Raw:
    """Raw MuJoCo: the same batch stepping the simulator uses, random controls, nothing else."""

    def __init__(self, body_name: str, num_envs: int, cfg: BenchConfig):
        model, self.substeps = _bench_model(body_name, cfg.solver)
        self.batch = mujoco.batch.Batch(model, num_envs, nthread=cfg.nthread, persistent=True)
        self.ctrl = self.batch.bind("ctrl")
        self.batch.reset()
        self.rng = np.random.default_rng(0)

    def __call__(self) -> None:
        self.ctrl[:] = self.rng.random(self.ctrl.shape)
        self.batch.step(nstep=self.substeps)


class _RawWarp:
    """Raw MuJoCo Warp: its batched step of the same model, random controls, nothing else; the
    rate counts finished steps (the device is synchronised before the clock is read)."""

    def __init__(self, body_name: str, num_envs: int, cfg: BenchConfig):
        from biomimic.sim.mujoco_warp import import_warp, warp_device

        self.wp, self.mjw = import_warp()
        model, self.substeps = _bench_model(body_name, cfg.solver)
        self.device = warp_device(torch.device(cfg.device))
        with self.wp.ScopedDevice(self.device):
            self.mw = self.mjw.put_model(model)
            self.dw = self.mjw.put_data(model, mujoco.MjData(model), nworld=num_envs, nconmax=cfg.solver.nconmax,
                                        njmax=cfg.solver.njmax)  # fmt: skip
        self.ctrl = self.wp.to_torch(self.dw.ctrl)
        self.gen = torch.Generator(device=self.ctrl.device).manual_seed(0)

    def __call__(self) -> None:
        self.ctrl.copy_(torch.rand(self.ctrl.shape, generator=self.gen, device=self.ctrl.device))
        with self.wp.ScopedDevice(self.device):
            for _ in range(self.substeps):
                self.mjw.step(self.mw, self.dw)
            self.wp.synchronize_device()


class _Env:
    """The imitation environment with random actions: physics, observations, reward, resets."""

    def __init__(self, body_name: str, num_envs: int, cfg: BenchConfig):
        self.task = make_task(_task_config(body_name, num_envs, cfg))
        self.task.reset()
        self.gen = torch.Generator(device=self.task.device).manual_seed(0)

    def __call__(self) -> None:
        n, dev = self.task.num_envs, self.task.device
        actions = {a: torch.rand(n, d, generator=self.gen, device=dev) * 2 - 1 for a, d in self.task.act_dims.items()}
        with torch_threads(1):  # as the trainer's rollouts run it
            self.task.step(actions)
        _synchronize(dev)


class _Train:
    """One PPO iteration: rollout with policy inference, then the update."""

    def __init__(self, body_name: str, num_envs: int, bench: BenchConfig, tmp: Path):
        cfg = TrainConfig(
            task=_task_config(body_name, num_envs, bench),
            ppo=PPOConfig(total_steps=10**12),
            runs_dir=str(tmp),
            run_name=f"{body_name}-{num_envs}",
            progress=False,
            checkpoint_every=10**9,
        )
        self.trainer = Trainer(cfg, tmp / cfg.run_name)
        self.obs = self.trainer.task.reset()
        self.steps = cfg.ppo.rollout_steps * num_envs

    def __call__(self) -> None:
        self.obs = self.trainer.iterate(self.obs)[0]
        _synchronize(self.trainer.task.device)


def _synchronize(device: torch.device) -> None:
    if device.type == "cuda":  # a rate counts finished work, not queued kernels
        torch.cuda.synchronize(device)


def measure(body: str, num_envs: int, cfg: BenchConfig, tmp: Path) -> dict:
    """Rates of raw, env and train, measured in alternating rounds so that drift in the
    machine's speed affects all three alike; each rate is the median over rounds, each ratio
    the median of the rounds' own ratios (a subject against the raw round just before it), so
    a slow spell of the machine does not land in one subject's figure only."""
    raw = _RawWarp if cfg.backend == "mujoco_warp" else _Raw
    subjects = {"raw": (raw(body, num_envs, cfg), 1, num_envs)}
    if body in BUNDLED or body == PAIR:
        subjects["env"] = (_Env(body, num_envs, cfg), 1, num_envs)
        if cfg.train:
            trainer = _Train(body, num_envs, cfg, tmp)
            subjects["train"] = (trainer, 0, trainer.steps)
    for fn, _, _ in subjects.values():
        fn()  # warm-up
    rates: dict[str, list[float]] = {k: [] for k in subjects}
    for _ in range(cfg.rounds):
        for key, (fn, _, items) in subjects.items():
            rates[key].append(_rate(fn, cfg.seconds / cfg.rounds, items))
    row = {"body": body, "num_envs": num_envs}
    raw = np.asarray(rates["raw"])
    row["raw_steps_per_s"] = float(np.median(raw))
    for key in ("env", "train"):
        if key in rates:
            row[f"{key}_steps_per_s"] = float(np.median(rates[key]))
            row[f"{key}_ratio"] = float(np.median(np.asarray(rates[key]) / raw))
    if "train" in subjects:
        subjects["train"][0].trainer.writer.close()
    return row


def run_benchmark(cfg: BenchConfig) -> list[dict]:
    import tempfile

    check_device(cfg.device)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for body in cfg.bodies:
            for n in cfg.batch_sizes:
                row = measure(body, n, cfg, Path(tmp))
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
