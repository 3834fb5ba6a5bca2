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
    max_heading_deg: float = 45.0
    """An episode facing further than this from the reference's walking direction has failed
    (a body that turned round walks, but not the walk it was asked for)."""
    min_speed_fraction: float = 0.5
    """An episode whose forward speed over `slow_window_s` falls below this share of the
    reference's speed has failed (marking time is not walking)."""
    slow_window_s: float = 2.0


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
    muscle_velocity: np.ndarray  # (T, N, nu)
    muscle_force: np.ndarray  # (T, N, nu)
    start_frames: np.ndarray  # (N,) the reference frame each episode started from
    muscle_names: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)  # per episode: "", "fell", "heading" or "slow"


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
    keys = ("qpos", "qvel", "act", "torque", "foot_force", "alive", "muscle_velocity", "muscle_force")
    rec = {k: [] for k in keys}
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
        rec["muscle_velocity"].append(s.muscle_velocity.numpy().copy())
        rec["muscle_force"].append(s.muscle_force.numpy().copy())
        if not alive.any():
            break
    arrays = {k: np.stack(v) for k, v in rec.items()}
    fell = ~arrays["alive"][-1]
    q = arrays["qpos"][..., task.entity.root_q : task.entity.root_q + 7]
    left = off_course(q[..., :2], q[..., 3:7], task.body.info.forward_axis, task.dt, reference_speed(task), cfg)
    failures = ["fell" if f else "" for f in fell]
    for e, (frame, cause) in enumerate(left):
        if frame >= 0 and arrays["alive"][frame, e]:  # it left the course before any fall
            arrays["alive"][frame:, e] = False
            failures[e] = cause
    trace = Trace(
        dt=task.dt, start_frames=start_frames, muscle_names=task.body.muscle_names, failures=failures, **arrays
    )
    return trace, task


def reference_speed(task) -> float:
    """The speed (m/s) of the task's first reference clip: its root's travel per loop."""
    offset = task.ref.loop_offsets[0].cpu().numpy()
    return float(np.linalg.norm(offset[:2]) / (int(task.ref.lengths[0]) * task.dt))


def off_course(
    root_xy: np.ndarray, root_quat: np.ndarray, forward_axis, dt: float, speed: float, cfg: GaitEvalConfig
) -> list[tuple[int, str]]:
    """Per episode, the first frame it leaves the reference's course and why, or (-1, ""):
    "heading" when the body faces more than `cfg.max_heading_deg` from the walking direction
    (+x), "slow" when its forward speed over the last `cfg.slow_window_s` is below
    `cfg.min_speed_fraction` of `speed`. (T, N, 2) positions, (T, N, 4) quaternions (w, x, y, z)."""
    w, xyz = root_quat[..., :1], root_quat[..., 1:]
    v = np.broadcast_to(np.asarray(forward_axis, dtype=np.float64), xyz.shape)
    t = 2.0 * np.cross(xyz, v)
    facing = v + w * t + np.cross(xyz, t)  # the quaternion's rotation of the body's forward axis
    heading = np.degrees(np.abs(np.arctan2(facing[..., 1], facing[..., 0])))
    window = max(1, int(round(cfg.slow_window_s / dt)))
    slow = np.zeros(heading.shape, dtype=bool)
    if len(root_xy) > window:
        slow[window:] = (root_xy[window:, :, 0] - root_xy[:-window, :, 0]) / (
            window * dt
        ) < cfg.min_speed_fraction * speed
    out = []
    for e in range(heading.shape[1]):
        turned, stalled = np.flatnonzero(heading[:, e] > cfg.max_heading_deg), np.flatnonzero(slow[:, e])
        firsts = [(int(f[0]), cause) for f, cause in ((turned, "heading"), (stalled, "slow")) if len(f)]
        out.append(min(firsts) if firsts else (-1, ""))
    return out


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


def reference_events(body_name: str, model, source: str = "walk") -> tuple[Motion, dict[str, GaitEvents]]:
    """The walk a run tracks (`source`: its task's motion, 'walk' for the body's bundled one)
    at the 100 Hz control rate and its gait events per side (a sole point of the foot within
    5 mm of the floor is contact)."""
    walk = load_motion(source, body_name).resample(100.0, model)
    heights = foot_heights(model, walk.qpos)
    events = {side: detect_events(1000.0 * (heights[:, k] < 0.005), 0.01) for k, side in enumerate(SIDES)}
    for k, (side, ev) in enumerate(events.items()):
        if len(ev.heel_strikes) < 2:  # a swing foot that never rises 5 mm: no cycles to compare with
            raise ConfigError(
                f"the {_walk_name(source, body_name)} has {len(ev.heel_strikes)} {side} heel strikes by foot height "
                f"(its swing foot stays within 5 mm of the floor; highest {heights[:, k].max():.3f} m): "
                "rebuild it with more swing clearance (biomimic build-walk --swing-lift)"
            )
    return walk, events


def _walk_name(source: str, body_name: str) -> str:
    return f"bundled {body_name} walk" if source == "walk" else f"reference walk {source}"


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
            episodes.append({"survival_s": T * trace.dt, "cycles": 0, "start_frame": int(trace.start_frames[e])})
            continue
        events: dict[str, GaitEvents] = {
            side: detect_events(trace.foot_force[:T, e, k], trace.dt) for k, side in enumerate(SIDES)
        }
        st = spatiotemporal(trace.qpos[:T, e, :2], events, trace.dt, heading)
        episodes.append(
            {
                "survival_s": T * trace.dt,
                "walked_full": bool(alive.all()),
                "failure": trace.failures[e] if trace.failures else "",
                "start_frame": int(trace.start_frames[e]),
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
