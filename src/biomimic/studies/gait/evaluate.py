"""Walk a trained policy for long seeded episodes on level or rough ground and measure its gait.

Episodes do not end on tracking error here, only on a fall (pelvis below a fraction of its
standing height, as the thesis terminates) or an unstable simulation: the question is how long
the body walks and how, not how closely it follows the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import torch

from biomimic.analysis.gait import (
    CYCLE_POINTS,
    GaitEvents,
    cycle_curves,
    cycles,
    detect_events,
    joint_work,
    rmse,
    spatiotemporal,
)
from biomimic.analysis.playback import play
from biomimic.analysis.policy import load_policy
from biomimic.errors import ConfigError
from biomimic.motion.library import load_motion
from biomimic.motion.motion import Motion
from biomimic.motion.quality import foot_heights

GAIT_JOINTS = ("hip_flexion", "hip_adduction", "knee_angle", "ankle_angle")
SIDES = {"right": "r", "left": "l"}
# Muscles whose activity rises on uneven ground in human data (soleus, gastrocnemius, vasti,
# gluteus maximus, tibialis anterior), by name prefix in the myo models.
STANCE_MUSCLES = (
    "soleus",
    "gastroc",
    "gasmed",
    "gaslat",
    "vasti",
    "vasint",
    "vaslat",
    "vasmed",
    "glutmax",
    "glmax",
    "tibant",
)


@dataclass
class GaitEvalConfig:
    episodes: int = 10
    seconds: float = 20.0
    seed: int = 0
    rough_height: float = 0.06
    terrain_seed: int = 100
    """Rough ground: episode e walks on the terrain of seed terrain_seed + e; training draws from
    seeds 0 up to its ground_variants, so these are grounds the policy has not seen."""
    fall_height_fraction: float = 0.86
    """Fall when the pelvis is below this fraction of its standing height (the thesis' 0.8 m on
    its model's ~0.93 m standing pelvis)."""
    checkpoint: str = "latest.pt"
    start_sweep: int = 0
    """Also walk this many episodes from start frames spread evenly over the reference walk
    (`sweep_seconds` each) and report which phases of the gait cycle the policy falls from:
    start robustness apart from gait robustness. 0: no sweep."""
    sweep_seconds: float = 5.0


@dataclass
class Trace:
    """What one batch of episodes recorded, per step (T, N, ...)."""

    dt: float
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    torque: np.ndarray
    foot_force: np.ndarray  # (T, N, 2: right, left)
    alive: np.ndarray  # (T, N)
    start_frames: np.ndarray  # (N,) the reference frame each episode started from
    muscle_names: list[str] = field(default_factory=list)


def _joint_signals(model: mujoco.MjModel, opensim_signs: dict) -> dict[str, tuple[int, int, float]]:
    """joint name -> (qpos address, dof address, sign to OpenSim convention)."""
    out = {}
    for joint in GAIT_JOINTS:
        for s in SIDES.values():
            name = f"{joint}_{s}"
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid >= 0:
                out[name] = (int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid]), opensim_signs.get(name, 1.0))
    return out


def rollout(
    run_dir: Path,
    terrain: str,
    cfg: GaitEvalConfig,
    progress: bool = True,
    start_fractions: np.ndarray | None = None,
    seconds: float | None = None,
) -> tuple[Trace, object]:
    """`cfg.episodes` episodes from seeded reference-state starts, or one from each of
    `start_fractions` (0-1) of the way through the reference."""
    steps = int(round((seconds or cfg.seconds) * 100))
    episodes = cfg.episodes if start_fractions is None else len(start_fractions)
    _, task, policies = load_policy(
        Path(run_dir),
        episodes,
        steps + 10,
        cfg.seed,
        cfg.checkpoint,
        site_deviation_threshold=math.inf,
        root_deviation_threshold=math.inf,
        terrain=terrain,
        terrain_height=cfg.rough_height,
        terrain_seed=cfg.terrain_seed,
        ground_variants=episodes if terrain == "rough" else 1,
        friction_range=(),  # the scene's friction: the same ground contact as level ground
    )
    fall_height = cfg.fall_height_fraction * task.ref.mean_root_height()
    starts = None
    if start_fractions is not None:
        starts = (torch.as_tensor(start_fractions) * int(task.ref.lengths[0])).long()
    obs = task.reset(starts)
    start_frames = task.start.cpu().numpy().copy()  # before the task restarts ended episodes
    alive = torch.ones(episodes, dtype=torch.bool)
    rec = {k: [] for k in ("qpos", "qvel", "act", "torque", "foot_force", "alive")}
    for step in play(task, policies, obs, steps, progress, f"gait {terrain}"):
        s = step.state
        fell = s.entity(task.entity).root_height < fall_height
        alive &= ~(fell | step.result.terminated)
        ff = s.foot_force
        rec["qpos"].append(s.qpos.numpy().copy())
        rec["qvel"].append(s.qvel.numpy().copy())
        rec["act"].append(s.act.numpy().copy())
        rec["torque"].append(s.actuator_torque.numpy().copy())
        rec["foot_force"].append(torch.stack([ff[:, 0] + ff[:, 1], ff[:, 2] + ff[:, 3]], dim=1).numpy())
        rec["alive"].append(alive.numpy().copy())
        if not alive.any():
            break
    arrays = {k: np.stack(v) for k, v in rec.items()}
    return Trace(dt=task.dt, start_frames=start_frames, muscle_names=task.body.muscle_names, **arrays), task


def start_sweep(
    run_dir: Path, terrain: str, cfg: GaitEvalConfig, heel_strikes: np.ndarray, progress: bool = True
) -> dict:
    """Start robustness apart from gait robustness: `cfg.start_sweep` episodes of
    `cfg.sweep_seconds` from start frames spread evenly over the reference walk; how many
    walk, and the gait phase (% of the reference cycle after the right `heel_strikes` of the
    reference, in its frames) of those that fall."""
    if cfg.start_sweep < 1 or cfg.sweep_seconds <= 0:
        raise ConfigError(f"start sweep needs starts >= 1 and seconds > 0, got {cfg.start_sweep}, {cfg.sweep_seconds}")
    fractions = np.arange(cfg.start_sweep) / cfg.start_sweep
    trace, _ = rollout(run_dir, terrain, cfg, progress, start_fractions=fractions, seconds=cfg.sweep_seconds)
    starts = trace.start_frames
    walked = trace.alive[-1]
    phases = cycle_phase_pct(starts[~walked], heel_strikes)
    return {
        "starts": len(starts),
        "walked": int(walked.sum()),
        "seconds": cfg.sweep_seconds,
        "start_frames": starts.tolist(),
        "failed_start_frames": starts[~walked].tolist(),
        "failed_phase_pct": [round(float(p), 1) for p in phases],
        "failed_survival_s": [round(float(t), 2) for t in trace.alive.sum(axis=0)[~walked] * trace.dt],
    }


def cycle_phase_pct(frames: np.ndarray, strikes: np.ndarray) -> np.ndarray:
    """Where each frame lies in its gait cycle (0-100 %), given the heel-strike frames of a
    periodic walk."""
    period = float(np.median(np.diff(strikes)))
    return 100.0 * np.remainder(np.asarray(frames, dtype=float) - strikes[0], period) / period


def reference_events(body_name: str, model) -> tuple[Motion, dict[str, GaitEvents]]:
    """The body's bundled walk at the 100 Hz control rate and its gait events per side (a sole
    point of the foot within 5 mm of the floor is contact)."""
    walk = load_motion("walk", body_name).resample(100.0, model)
    heights = foot_heights(model, walk.qpos)
    return walk, {side: detect_events(1000.0 * (heights[:, k] < 0.005), 0.01) for k, side in enumerate(SIDES)}


def reference_cycles(walk: Motion, events: dict[str, GaitEvents], model, opensim_signs: dict) -> dict[str, np.ndarray]:
    """(C, 101) cycle curves of each gait joint of the reference walk and its events
    (`reference_events`; degrees, OpenSim signs), cycles cut at its own heel strikes."""
    signals = _joint_signals(model, opensim_signs)
    out = {}
    for side, s in SIDES.items():
        for joint in GAIT_JOINTS:
            name = f"{joint}_{s}"
            if name in signals:
                qadr, _, sign = signals[name]
                out[name] = cycle_curves(np.rad2deg(sign * walk.qpos[:, qadr]), events[side].heel_strikes)
    return out


def analyse(trace: Trace, task, reference: dict[str, np.ndarray]) -> dict:
    """Per-episode and pooled gait figures from a rollout."""
    model = task.body.model
    signals = _joint_signals(model, task.body.info.opensim_signs)
    heading = np.array([1.0, 0.0])  # the walk goes along +x
    N = trace.alive.shape[1]
    ref_mean = {k: v.mean(axis=0) for k, v in reference.items()}
    episodes, curves = [], {k: [] for k in signals}
    first_rmse = {k: [] for k in signals}
    all_rmse = {k: [] for k in signals}
    work = {f"{j}_{s}": {"positive": [], "negative": []} for j in ("hip_flexion", "knee_angle") for s in SIDES.values()}
    act_sum, act_frames = np.zeros(trace.act.shape[2]), 0
    for e in range(N):
        alive = trace.alive[:, e]
        T = int(alive.sum()) if not alive.all() else len(alive)
        if T < 2:
            episodes.append({"survival_s": T * trace.dt, "cycles": 0})
            continue
        events: dict[str, GaitEvents] = {
            side: detect_events(trace.foot_force[:T, e, k], trace.dt) for k, side in enumerate(SIDES)
        }
        st = spatiotemporal(trace.qpos[:T, e, :2], events, trace.dt, heading)
        episodes.append(
            {
                "survival_s": T * trace.dt,
                "walked_full": bool(alive.all()),
                "cycles": len(cycles(events["right"].heel_strikes)),
                "speed_m_s": st.speed_m_s,
                "stride_length_m": st.stride_length_m,
                "cadence_steps_min": st.cadence_steps_min,
                "stance_fraction": st.stance_fraction,
            }
        )
        act_sum += trace.act[:T, e].sum(axis=0)
        act_frames += T
        for side, s in SIDES.items():
            hs = events[side].heel_strikes
            for name, (qadr, dadr, sign) in signals.items():
                if not name.endswith(f"_{s}"):
                    continue
                c = cycle_curves(np.rad2deg(sign * trace.qpos[:T, e, qadr]), hs[hs < T])
                if len(c) == 0:
                    continue
                curves[name].append(c)
                if name in ref_mean:
                    errs = [rmse(row, ref_mean[name]) for row in c]
                    first_rmse[name].append(errs[0])
                    all_rmse[name] += errs
                if name in work:
                    for a, b in cycles(hs[hs < T]):
                        pos, neg = joint_work(trace.torque[a:b, e, dadr], trace.qvel[a:b, e, dadr], trace.dt)
                        work[name]["positive"].append(pos)
                        work[name]["negative"].append(neg)
    mean = lambda xs: float(np.mean(xs)) if len(xs) else float("nan")  # noqa: E731
    table = {}
    for joint in GAIT_JOINTS:
        r, lft = f"{joint}_r", f"{joint}_l"
        if r in signals and lft in signals:
            row = {
                "right_first_cycle": mean(first_rmse[r]),
                "left_first_cycle": mean(first_rmse[lft]),
                "right_all_cycles": mean(all_rmse[r]),
                "left_all_cycles": mean(all_rmse[lft]),
            }
            row["left_right_difference_first"] = abs(row["left_first_cycle"] - row["right_first_cycle"])
            table[joint] = row
    finished = [ep for ep in episodes if ep.get("cycles", 0) > 0]
    return {
        "episodes": episodes,
        "walked_full": int(sum(ep.get("walked_full", False) for ep in episodes)),
        "survival_s_mean": mean([ep["survival_s"] for ep in episodes]),
        "cycles_mean": mean([ep["cycles"] for ep in episodes]),
        "speed_m_s": mean([ep["speed_m_s"] for ep in finished]),
        "stride_length_m": mean([ep["stride_length_m"] for ep in finished if np.isfinite(ep["stride_length_m"])]),
        "cadence_steps_min": mean([ep["cadence_steps_min"] for ep in finished if np.isfinite(ep["cadence_steps_min"])]),
        "rmse_deg": table,
        "activation": dict(zip(trace.muscle_names, (act_sum / max(act_frames, 1)).tolist(), strict=True)),
        "joint_work_j_per_cycle": {k: {s: mean(v[s]) for s in v} for k, v in work.items()},
        "curves": {k: np.concatenate(v).tolist() if v else [] for k, v in curves.items()},
        "cycle_points": CYCLE_POINTS,
    }
