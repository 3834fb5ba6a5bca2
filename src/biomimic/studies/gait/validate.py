"""`biomimic validate`: a walking policy and its reference walk against normative human gait.

Both are measured by the same pipeline, so reference error and tracking error are seen apart:
per-foot vertical ground force over the cycle (the policy's from its contacts, the reference's
implied by its centre of mass; `analysis.kinetics`), centre-of-pressure progression, joint
moments and powers by inverse dynamics, sagittal angles against normative mean ± SD, muscle
on/off timing against normative EMG timing, temporal-distance parameters, pelvis tilt, mean
activation and a metabolic cost of transport (`analysis.metabolics`). Kinematics are low-pass
filtered before differentiation (6 Hz, as gait labs filter before inverse dynamics).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from biomimic.analysis.gait import CYCLE_POINTS, cycle_curves, cycles, detect_events, rmse, spatiotemporal
from biomimic.analysis.kinetics import GroundForces, contact_forces, implied_forces, inverse_dynamics, project_coupled
from biomimic.analysis.metabolics import cost_of_transport, metabolic_power, muscle_geometry
from biomimic.analysis.normative import (
    COST_OF_TRANSPORT_GROSS,
    GAIT_RANGES,
    MUSCLE_TIMING,
    MUSCLE_TIMING_SOURCE,
    NormativeCurve,
    load_normative_csv,
    sagittal_normative,
    timing_mask,
)
from biomimic.errors import ConfigError
from biomimic.motion.kinematics import finite_difference_qvel
from biomimic.motion.quality import foot_heights, sole_markers
from biomimic.motion.signals import low_pass

SIDES = {"right": "r", "left": "l"}
SAGITTAL = ("hip_flexion", "knee_angle", "ankle_angle")
UNLOADED_BW = 0.5
LOADING_BW = 0.1  # a foot "lands" each time its force rises through this within one stance


@dataclass
class ValidateConfig:
    episodes: int = 10
    seconds: float = 20.0
    seed: int = 0
    checkpoint: str = "latest.pt"
    normative: Path | None = None
    """A CSV of the lab's own normative sagittal curves (`percent`, `JOINT_mean`, `JOINT_sd`)."""
    filter_hz: float = 6.0
    """Low-pass cut-off for kinematics before velocities and accelerations (0: none)."""


@dataclass
class Walk:
    """One walking sequence to validate: states at `dt`, its ground forces, and (for a
    simulation) muscle states."""

    qpos: np.ndarray
    qvel: np.ndarray
    dt: float
    grf: GroundForces
    act: np.ndarray | None = None
    muscle_velocity: np.ndarray | None = None
    muscle_force: np.ndarray | None = None
    muscle_torque: np.ndarray | None = None  # (T, nv) the muscles' generalized force
    qacc: np.ndarray | None = None  # (T, nv) a simulation's own accelerations


def _dof(model: mujoco.MjModel, joint: str) -> tuple[int, int] | None:
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    return None if j < 0 else (int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]))


def _pelvis_tilt(model: mujoco.MjModel, qpos: np.ndarray, forward_axis) -> np.ndarray:
    """(T,) degrees the pelvis' forward direction points below the horizontal."""
    pelvis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    local = data.xmat[pelvis].reshape(3, 3).T @ np.asarray(forward_axis, dtype=np.float64)
    out = np.empty(len(qpos))
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        out[t] = -np.degrees(np.arcsin(np.clip((data.xmat[pelvis].reshape(3, 3) @ local)[2], -1, 1)))
    return out


def _cop_progression(model, walk: Walk, side_index: int, markers, stance: list[tuple[int, int]]) -> list[float]:
    """Mean centre-of-pressure position along the foot (0 heel, 1 toe) at 10, 50 and 90 % of stance."""
    heel_body, heel_local = markers[0]
    toe_body, toe_local = markers[1]
    data = mujoco.MjData(model)
    rows = []
    for a, b in stance:
        row = []
        for frac in (0.1, 0.5, 0.9):
            t = a + int(frac * (b - a - 1))
            data.qpos[:] = walk.qpos[t]
            mujoco.mj_kinematics(model, data)
            heel = data.xpos[heel_body] + data.xmat[heel_body].reshape(3, 3) @ heel_local
            toe = data.xpos[toe_body] + data.xmat[toe_body].reshape(3, 3) @ toe_local
            axis = (toe - heel)[:2]
            cop = walk.grf.cop[t, side_index, :2]
            row.append(float((cop - heel[:2]) @ axis / (axis @ axis)) if np.all(np.isfinite(cop)) else np.nan)
        rows.append(row)
    return np.nanmean(np.array(rows), axis=0).tolist() if rows else [np.nan] * 3


def stance_spans(contact: np.ndarray, strikes: np.ndarray) -> list[tuple[int, int]]:
    """[heel strike, toe off) of each whole cycle of one foot (to the next strike if it never lifts)."""
    return [(a, a + int(np.argmin(contact[a:b])) if not contact[a:b].all() else b) for a, b in cycles(strikes)]


def _grf_cycle_figures(force_bw: np.ndarray, stance: list[tuple[int, int]]) -> dict:
    """Peaks, trough and landings per stance of one foot's vertical force (body weights)."""
    peaks1, peaks2, troughs, landings = [], [], [], []
    for a, off in stance:
        f = force_bw[a:off]
        if len(f) < 6:
            continue
        mid = len(f) // 2
        i1, i2 = int(np.argmax(f[:mid])), mid + int(np.argmax(f[mid:]))
        peaks1.append(float(f[i1]))
        peaks2.append(float(f[i2]))
        troughs.append(float(f[i1 : i2 + 1].min()))
        above = f > LOADING_BW
        landings.append(int(above[0]) + int(np.sum(above[1:] & ~above[:-1])))
    mean = lambda xs: float(np.mean(xs)) if xs else float("nan")  # noqa: E731
    return {
        "first_peak_bw": mean(peaks1),
        "second_peak_bw": mean(peaks2),
        "trough_bw": mean(troughs),
        "landings_per_stance": mean(landings),
    }


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    if np.std(a) < 1e-9 or np.std(b) < 1e-9:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def analyse_walk(
    model: mujoco.MjModel,
    info,
    walk: Walk,
    normative: dict[str, NormativeCurve],
    muscle_names=(),
    cutoff_hz: float = 6.0,
) -> dict:
    """Every figure of the report for one walk; the curves (101 points) kept for the plots."""
    dt = walk.dt
    mass = float(model.body_subtreemass[1])
    bw = mass * -model.opt.gravity[2]
    vertical = walk.grf.vertical / bw
    events = {side: detect_events(walk.grf.vertical[:, k], dt) for k, side in enumerate(SIDES)}
    contact = np.stack([events[s].contact for s in SIDES], axis=1)
    heading = np.array([1.0, 0.0])
    st = spatiotemporal(walk.qpos[:, :2], events, dt, heading)
    in_cycles = np.zeros(len(walk.qpos), dtype=bool)
    for a, b in cycles(events["right"].heel_strikes):
        in_cycles[a:b] = True
    span = in_cycles if in_cycles.any() else np.ones_like(in_cycles)
    out: dict = {
        "cycles": len(cycles(events["right"].heel_strikes)),
        "temporal": {
            "speed_m_s": st.speed_m_s,
            "stride_length_m": st.stride_length_m,
            "cadence_steps_min": st.cadence_steps_min,
            "stance_pct": 100 * st.stance_fraction,
            "double_support_pct": 100 * float(contact[span].all(axis=1).mean()),
        },
        "grf": {"unloaded_pct": 100 * float((vertical.sum(axis=1)[span] < UNLOADED_BW).mean())},
        "curves": {},
    }
    qvel = walk.qvel if walk.qacc is not None else low_pass(walk.qvel, dt, cutoff_hz)
    ident = inverse_dynamics(model, walk.qpos, qvel, dt, walk.grf, walk.qacc)
    out["residual_force_bw"] = float(np.linalg.norm(ident.residual_force[span], axis=1).mean() / bw)
    markers = sole_markers(model, np.asarray(info.forward_axis))
    tilt = _pelvis_tilt(model, walk.qpos, info.forward_axis)
    tilt_ranges = [float(np.ptp(tilt[a : b + 1])) for a, b in cycles(events["right"].heel_strikes)]
    out["pelvis_tilt_range_deg"] = float(np.mean(tilt_ranges)) if tilt_ranges else float("nan")
    signs = info.opensim_signs
    for k, (side, s) in enumerate(SIDES.items()):
        hs = events[side].heel_strikes
        stance = stance_spans(events[side].contact, hs)
        out["grf"][side] = _grf_cycle_figures(vertical[:, k], stance)
        out["grf"][side]["cop_progression_10_50_90"] = _cop_progression(model, walk, k, markers[side], stance)
        out["curves"][f"grf_{side}"] = cycle_curves(vertical[:, k], hs).mean(axis=0).tolist() if len(hs) > 1 else []
        for joint in SAGITTAL:
            adr = _dof(model, f"{joint}_{s}")
            if adr is None or len(hs) < 2:
                continue
            qadr, dadr = adr
            sign = signs.get(f"{joint}_{s}", 1.0)
            angle = cycle_curves(np.degrees(sign * walk.qpos[:, qadr]), hs).mean(axis=0)
            moment = cycle_curves(sign * ident.moments[:, dadr] / mass, hs).mean(axis=0)
            power = cycle_curves(ident.moments[:, dadr] * qvel[:, dadr] / mass, hs).mean(axis=0)
            name = f"{joint}_{s}"
            out["curves"][name] = angle.tolist()
            out["curves"][f"{name}_moment"] = moment.tolist()
            out["curves"][f"{name}_power"] = power.tolist()
            row = {"peak_moment_n_m_kg": float(np.abs(moment).max()), "peak_power_w_kg": float(np.abs(power).max())}
            if joint in normative:
                ref = normative[joint]
                row |= {
                    "correlation": _correlation(angle, ref.mean),
                    "rmse_deg": rmse(angle, ref.mean),
                    "within_1sd_pct": 100 * float((np.abs(angle - ref.mean) <= ref.sd).mean()),
                }
            if joint == "knee_angle":
                swing = angle[50:]
                row |= {"swing_peak_deg": float(swing.max()), "swing_peak_pct": float(50 + np.argmax(swing))}
            if walk.muscle_torque is not None:
                muscle = cycle_curves(sign * walk.muscle_torque[:, dadr] / mass, hs).mean(axis=0)
                row["id_vs_muscle_moment_correlation"] = _correlation(moment, muscle)
            out.setdefault("joints", {})[name] = row
    if walk.act is not None and len(muscle_names):
        out |= _muscle_figures(model, walk, muscle_names, events["right"].heel_strikes, span, mass, st.speed_m_s)
        hs = events["right"].heel_strikes
        for i, name in enumerate(muscle_names):
            if name.endswith("_r") and len(hs) > 1:
                out["curves"][f"act_{name}"] = cycle_curves(walk.act[:, i], hs).mean(axis=0).tolist()
    return out


def _muscle_figures(model, walk: Walk, names, strikes, span, mass: float, speed: float) -> dict:
    """Mean activations, on/off timing against normative EMG timing, metabolic cost."""
    timing = {}
    for muscle, spans in MUSCLE_TIMING.items():
        name = f"{muscle}_r"
        if name not in names or len(strikes) < 2:
            continue
        curve = cycle_curves(walk.act[:, list(names).index(name)], strikes).mean(axis=0)
        on = curve >= 0.3 * curve.max()
        expected = timing_mask(spans)
        timing[name] = {
            "jaccard": float((on & expected).sum() / max((on | expected).sum(), 1)),
            "on": on.astype(float).tolist(),  # pooled: the share of walks with it on
        }
    l0, muscle_mass = muscle_geometry(model)
    power = metabolic_power(walk.act[span], walk.muscle_velocity[span], walk.muscle_force[span], l0, muscle_mass)
    return {
        "activation_mean": dict(zip(names, walk.act[span].mean(axis=0).tolist(), strict=True)),
        "timing": timing,
        "timing_jaccard_mean": float(np.mean([t["jaccard"] for t in timing.values()])) if timing else float("nan"),
        "metabolics": cost_of_transport(power, mass, speed),
    }


def reference_walk(body_name: str, model: mujoco.MjModel, cutoff_hz: float, source: str = "walk") -> Walk:
    """The walk a run tracks (`source`: its task's motion, 'walk' for the body's bundled one) at
    100 Hz with the ground force its centre of mass implies
    (a foot within 2 mm of the floor is in contact: the bundled walk's swing foot skims the
    floor at 4 mm, so the gait study's 5 mm would hold it in stance)."""
    from biomimic.motion.library import load_motion

    walk = load_motion(source, body_name).resample(100.0, model)
    contact = foot_heights(model, walk.qpos) < 0.002
    # velocities from the poses themselves, so the joints' accelerations and the centre of
    # mass's (hence the ground force) describe one motion: inverse dynamics then balances
    qvel = finite_difference_qvel(model, walk.qpos, 100.0)
    return Walk(walk.qpos, qvel, 0.01, implied_forces(model, walk.qpos, 0.01, contact, cutoff_hz))


def simulated_walks(run_dir: Path, cfg: ValidateConfig, progress: bool = True) -> tuple[list[Walk], object]:
    """The policy's episodes on level ground (each cut where it fell, turned or stalled), with
    their contact forces and accelerations."""
    from biomimic.studies.gait.evaluate import GaitEvalConfig, rollout

    gait_cfg = GaitEvalConfig(episodes=cfg.episodes, seconds=cfg.seconds, seed=cfg.seed, checkpoint=cfg.checkpoint)
    trace, task = rollout(run_dir, "level", gait_cfg, progress)
    model = task.body.model
    walks = []
    for e in range(trace.alive.shape[1]):
        T = int(trace.alive[:, e].sum())
        if T < 100:
            continue
        q, v, a = trace.qpos[:T, e], trace.qvel[:T, e], trace.act[:T, e]
        grf, qacc = contact_forces(model, q, v, a)
        walks.append(
            Walk(
                q.astype(np.float64),
                v.astype(np.float64),
                trace.dt,
                grf,
                act=a,
                muscle_velocity=trace.muscle_velocity[:T, e],
                muscle_force=trace.muscle_force[:T, e],
                muscle_torque=project_coupled(model, q, trace.torque[:T, e]),
                qacc=qacc,
            )
        )
    return walks, task


def against_reference(policy: dict, reference: dict) -> dict:
    """MuscleMimic's validation figures: per joint, the correlation of the policy's mean cycle
    with the reference's, for the angle and for the moment (the reference's by inverse dynamics)."""
    out = {}
    for joint in policy.get("joints", {}):
        pair = [(policy["curves"].get(joint + k), reference["curves"].get(joint + k)) for k in ("", "_moment")]
        if all(a and b for a, b in pair):
            out[joint] = {
                "angle_correlation": _correlation(np.array(pair[0][0]), np.array(pair[0][1])),
                "moment_correlation": _correlation(np.array(pair[1][0]), np.array(pair[1][1])),
            }
    return out


def pool(results: list[dict]) -> dict:
    """Mean of each number over the walks (NaN-aware), curves averaged point by point."""

    def merge(items: list):
        first = items[0]
        if isinstance(first, dict):
            return {k: merge([d[k] for d in items if k in d]) for k in first}
        if isinstance(first, list):
            if first and all(isinstance(x, (int, float)) for x in first) and len({len(x) for x in items}) == 1:
                return np.nanmean(np.array(items, dtype=np.float64), axis=0).tolist()
            return first
        if isinstance(first, (int, float)):
            vals = np.array(items, dtype=np.float64)
            return float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
        return first

    return merge(results)


def validate(run_dir: Path, out_dir: Path, cfg: ValidateConfig, progress: bool = True, label: str = "") -> dict:
    """Report (Markdown, plots, JSON) of a walking run and its reference, in `out_dir`; the
    run is named `label` there (default: its path)."""
    from biomimic.studies.gait.validate_report import write_report

    normative = load_normative_csv(cfg.normative) if cfg.normative else sagittal_normative()
    walks, task = simulated_walks(Path(run_dir), cfg, progress)
    if not walks:
        raise ConfigError(f"{run_dir}: no episode walked a second; nothing to validate")
    model, info = task.body.model, task.body.info
    names = task.body.muscle_names
    policy = pool([analyse_walk(model, info, w, normative, names, cfg.filter_hz) for w in walks])
    policy["episodes"] = len(walks)
    policy["seconds"] = float(np.mean([len(w.qpos) * w.dt for w in walks]))
    walk = reference_walk(info.name, model, cfg.filter_hz, task.cfg.motion)
    reference = analyse_walk(model, info, walk, normative, (), cfg.filter_hz)
    policy["against_reference"] = against_reference(policy, reference)
    results = {
        "run": label or str(run_dir),
        "config": {k: str(v) if isinstance(v, Path) else v for k, v in vars(cfg).items()},
        "normative": {
            "sagittal": next(iter(normative.values())).source,
            "timing": MUSCLE_TIMING_SOURCE,
            "ranges": GAIT_RANGES,
            "cost_of_transport_gross_j_kg_m": COST_OF_TRANSPORT_GROSS,
        },
        "policy": policy,
        "reference": reference,
        "normative_curves": {j: {"mean": c.mean.tolist(), "sd": c.sd.tolist()} for j, c in normative.items()},
        "cycle_points": CYCLE_POINTS,
    }
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "validation.json").write_text(json.dumps(results, indent=1, allow_nan=True))
    write_report(results, out_dir)
    return results
