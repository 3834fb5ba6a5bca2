"""The gait report: Markdown with PNG figures, from `gait_eval` results on one or two terrains.

Figures follow the thesis' layout: joint-angle curves over the reference band (its Figure 4.2),
per-joint RMSE left and right (Table 4.1), mean muscle activation on level vs rough ground
(Table 4.2), plus joint work, survival and spatio-temporal figures and the learning curves.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from biomimic.studies.gait.evaluate import GAIT_JOINTS, STANCE_MUSCLES  # noqa: E402

TITLES = {
    "hip_flexion": "hip flexion",
    "hip_adduction": "hip adduction",
    "knee_angle": "knee flexion",
    "ankle_angle": "ankle dorsiflexion",
}


# The thesis' first-cycle RMSE (degrees, right / left; its Table 4.1), for comparison.
THESIS_RMSE = {"ankle_angle": (8.45, 12.97), "knee_angle": (9.87, 20.46), "hip_flexion": (9.38, 14.39)}


@dataclass
class Roles:
    """Which results answer which of the study's questions (labels of `results`)."""

    level: str | None = None  # walks the full time on level ground, speed, RMSE
    rough: str | None = None  # walks the full time on rough ground
    transfer: str | None = None  # the level policy on rough ground (the thesis' experiment; no target)
    activation: tuple[tuple[str, str], ...] = ()  # (level, rough) pairs of one policy
    learning_runs: dict[str, Path] = field(default_factory=dict)  # name -> run folder


def target_checks(results: dict[str, dict], roles: Roles, reference_speed: float) -> list[str]:
    """The gait study's acceptance figures, each with what was measured and whether it holds."""
    lines = []
    for label, share in ((roles.level, 1.0), (roles.rough, 0.8)):
        if label not in results:
            continue
        r = results[label]
        n = len(r["episodes"])
        need = int(np.ceil(share * n))
        lines.append(f"- {label}: {r['walked_full']}/{n} episodes walk the full time (target {need}/{n}): "
                     f"{'met' if r['walked_full'] >= need else 'not met'}")  # fmt: skip
    if roles.transfer in results:
        r = results[roles.transfer]
        walked = f"{r['walked_full']}/{len(r['episodes'])} walk the full time"
        lasted = f"mean {_fmt(r['survival_s_mean'], 1)} s, {_fmt(r['cycles_mean'], 1)} cycles"
        lines.append(f"- {roles.transfer} (the thesis' experiment, no target): {walked}, {lasted}")
    level = results.get(roles.level)
    if level is not None:
        speed = level["speed_m_s"]
        ok = np.isfinite(speed) and abs(speed - reference_speed) <= 0.1 * reference_speed
        lines.append(f"- {roles.level}: speed {_fmt(speed)} m/s vs reference {reference_speed:.2f} (within 10 %): "
                     f"{'met' if ok else 'not met'}")  # fmt: skip
        for joint, (right, _) in THESIS_RMSE.items():
            row = level["rmse_deg"].get(joint)
            if row is None:
                continue
            both = max(row["right_first_cycle"], row["left_first_cycle"])
            diff = row["left_right_difference_first"]
            ok = np.isfinite(both) and both < right and diff < 3.0
            lines.append(f"- {roles.level}: {TITLES[joint]} first-cycle RMSE R {_fmt(row['right_first_cycle'])} / "
                         f"L {_fmt(row['left_first_cycle'])} (target < {right} both sides), L-R {_fmt(diff)} "
                         f"(target < 3): {'met' if ok else 'not met'}")  # fmt: skip
    for a, b in roles.activation:
        if a in results and b in results:
            rises, stance = stance_rises(results[a], results[b])
            verdict = "met" if len(rises) > len(stance) / 2 else "not met"
            lines.append(f"- {b} vs {a}: stance-muscle activation rises for {len(rises)} of {len(stance)} "
                         f"(most, as in human data: {verdict})")  # fmt: skip
    return lines


def stance_rises(level: dict, rough: dict) -> tuple[list[str], list[str]]:
    """Stance muscles whose mean activation is higher on the rough result than the level one."""
    stance = [n for n in level["activation"] if n.startswith(STANCE_MUSCLES)]
    return [n for n in stance if rough["activation"][n] > level["activation"][n]], stance


def plot_angles(result: dict, reference: dict[str, np.ndarray], title: str, out: Path) -> Path:
    pct = np.linspace(0, 100, result["cycle_points"])
    fig, axes = plt.subplots(1, len(GAIT_JOINTS), figsize=(16, 3.6))
    for ax, joint in zip(axes, GAIT_JOINTS, strict=True):
        ref = reference.get(f"{joint}_r")
        if ref is not None and len(ref):
            m, sd = ref.mean(axis=0), ref.std(axis=0)
            ax.fill_between(pct, m - sd - 0.3, m + sd + 0.3, color="0.8", label="reference mean ± 1 SD")
            ax.plot(pct, m, color="0.4", lw=1)
        for side, s, color in (("right", "r", "C3"), ("left", "l", "C0")):
            c = np.asarray(result["curves"].get(f"{joint}_{s}", []))
            if len(c):
                ax.plot(pct, c.mean(axis=0), color=color, lw=2, label=f"{side} (mean of {len(c)} cycles)")
        ax.set_title(TITLES[joint])
        ax.set_xlabel("gait cycle (%)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("angle (deg)")
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_activation(results: dict[str, dict], out: Path) -> Path:
    names = list(next(iter(results.values()))["activation"])
    right = [n for n in names if n.endswith("_r")]
    fig, ax = plt.subplots(figsize=(12, 3.8))
    width = 0.8 / len(results)
    for k, (label, res) in enumerate(results.items()):
        ax.bar(np.arange(len(right)) + k * width, [res["activation"][n] for n in right], width, label=label)
    ax.set_xticks(np.arange(len(right)) + 0.4 - width / 2, [n[:-2] for n in right], rotation=60, fontsize=8)
    ax.set_ylabel("mean activation (right leg)")
    ax.legend()
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _fmt(x: float, digits: int = 2) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c == "-" else "_" for c in label).strip("_")


def survival_table(results: dict[str, dict]) -> list[str]:
    lines = [
        "| policy / terrain | episodes walking the full time | mean survival (s) | gait cycles (right, mean) "
        "| speed (m/s) | stride (m) | cadence (steps/min) |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, r in results.items():
        lines.append(
            f"| {label} | {r['walked_full']}/{len(r['episodes'])} | {_fmt(r['survival_s_mean'], 1)} | "
            f"{_fmt(r['cycles_mean'], 1)} | {_fmt(r['speed_m_s'])} | {_fmt(r['stride_length_m'])} | "
            f"{_fmt(r['cadence_steps_min'], 0)} |"
        )
    return lines


def start_sweep_table(results: dict[str, dict]) -> list[str]:
    """Start robustness (`--start-sweep`): which start phases a policy falls from."""
    swept = {label: r["start_sweep"] for label, r in results.items() if "start_sweep" in r}
    if not swept:
        return []
    lines = [
        "",
        "## Start robustness",
        "",
        "Episodes from start frames spread evenly over the reference walk, each as long as stated; the phase "
        "is where the start lies in the reference's gait cycle (0 % = right heel strike).",
        "",
        "| policy / terrain | starts that walk | episode (s) | phases that fail: fall, turn or stall (% of cycle) |",
        "|---|---|---|---|",
    ]
    for label, sw in swept.items():
        phases = ", ".join(f"{p:.0f}" for p in sorted(sw["failed_phase_pct"])) or "none"
        lines.append(f"| {label} | {sw['walked']}/{sw['starts']} | {sw['seconds']:g} | {phases} |")
    return lines


def angles_section(label: str, r: dict, reference: dict, out_dir: Path, header: str) -> list[str]:
    """Figure 4.2-style curves, Table 4.1-style RMSE and the joint work of one result."""
    png = plot_angles(r, reference, f"{header}: {label}", out_dir / f"angles_{_slug(label)}.png")
    lines = ["", f"## Joint angles, {label}", "", f"![joint angles]({png.name})", ""]
    lines += [
        "| joint | RMSE right, first cycle (deg) | left, first cycle | left-right difference "
        "| right, all cycles | left, all cycles | thesis, first cycle R / L |",
        "|---|---|---|---|---|---|---|",
    ]
    for joint, row in r["rmse_deg"].items():
        cells = ("right_first_cycle", "left_first_cycle", "left_right_difference_first")
        cells += ("right_all_cycles", "left_all_cycles")
        thesis = "{} / {}".format(*THESIS_RMSE[joint]) if joint in THESIS_RMSE else "–"
        lines.append(f"| {TITLES[joint]} | " + " | ".join(_fmt(row[c]) for c in cells) + f" | {thesis} |")
    lines += ["", "| joint work per cycle (J) | positive | negative |", "|---|---|---|"]
    for joint, w in r["joint_work_j_per_cycle"].items():
        lines.append(f"| {joint} | {_fmt(w['positive'])} | {_fmt(w['negative'])} |")
    return lines


def activation_section(level_label: str, rough_label: str, results: dict, out_dir: Path) -> list[str]:
    """Table 4.2: mean activation per muscle of one policy on level vs rough ground."""
    pair = {level_label: results[level_label], rough_label: results[rough_label]}
    png = plot_activation(pair, out_dir / f"activation_{_slug(rough_label)}.png")
    lines = ["", f"## Muscle activation, {rough_label} vs {level_label}", "", f"![activation]({png.name})", ""]
    lines += [f"| muscle | {level_label} | {rough_label} | change |", "|---|---|---|---|"]
    lo, hi = pair[level_label]["activation"], pair[rough_label]["activation"]
    for n in lo:
        lines.append(f"| {n} | {lo[n]:.3f} | {hi[n]:.3f} | {100 * (hi[n] - lo[n]) / max(lo[n], 1e-9):+.0f} % |")
    rises, stance = stance_rises(pair[level_label], pair[rough_label])
    lines += [
        "",
        "Stance muscles (soleus, gastrocnemii, vasti, gluteus maximus, tibialis anterior): activation is higher "
        f"on {rough_label} than on {level_label} for {len(rises)} of {len(stance)}"
        + (f" ({', '.join(rises)})." if rises else "."),
    ]
    return lines


def write_report(
    results: dict[str, dict],
    reference: dict,
    out_dir: Path,
    header: str,
    roles: Roles,
    reference_speed: float | None = None,
    preamble: list[str] = (),
) -> Path:
    """`results`: {label (e.g. 'level', 'walk-rough on rough'): analyse() output}."""
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [f"# Gait report: {header}", "", *preamble]
    if reference_speed is not None:
        lines += ["## Against the study's targets", "", *target_checks(results, roles, reference_speed), ""]
    lines += ["## Survival and spatio-temporal figures", "", *survival_table(results)]
    lines += start_sweep_table(results)
    for label, r in results.items():
        lines += angles_section(label, r, reference, out_dir, header)
    for a, b in roles.activation:
        lines += activation_section(a, b, results, out_dir)
    from biomimic.analysis.plots import plot_learning_curves

    for name, run_dir in roles.learning_runs.items():
        if (Path(run_dir) / "metrics.csv").is_file():
            png = plot_learning_curves(run_dir, out_dir / f"learning_curves_{_slug(name)}.png")
            lines += ["", f"## Learning curves, {name}", "", f"![learning curves]({png.name})"]
    ref_note = next(iter(reference.values()), np.zeros((0, 0)))
    lines += [
        "",
        f"Reference: the walk the policy tracks ({len(ref_note)} cycles of one measured subject, so its SD band is "
        "nearly zero; the grey band is widened by 0.3 deg to stay visible). Events: contact when a foot's "
        "vertical force passes 20 N (off below 10 N); cycles from heel strike to heel strike, 0-100 %.",
    ]
    slim = {k: {kk: vv for kk, vv in v.items() if kk != "curves"} for k, v in results.items()}
    (out_dir / "gait.json").write_text(json.dumps(slim, indent=1))
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _header(name: str, cfg) -> str:
    seeds = f"{cfg.terrain_seed}-{cfg.terrain_seed + cfg.episodes - 1}"
    return f"{name} ({cfg.episodes} episodes of {cfg.seconds:g} s, seed {cfg.seed}; rough terrain seeds {seeds})"


def evaluate(evaluations: dict[str, tuple[Path, str]], cfg, progress: bool = True) -> tuple[dict, dict, float]:
    """Roll each (run, terrain) out and analyse it: results by label, the reference cycles and
    the reference walking speed."""
    from biomimic.studies.gait.evaluate import analyse, reference_cycles, reference_events, rollout, start_sweep

    results, reference, walk = {}, None, None
    for label, (run_dir, terrain) in evaluations.items():
        trace, task = rollout(Path(run_dir), terrain, cfg, progress)
        if reference is None:  # the walk the first run tracks, loaded once for every evaluation
            body = task.body
            walk, events = reference_events(body.info.name, body.model, task.cfg.motion)
            reference = reference_cycles(walk, events, body.model, body.info.opensim_signs)
        results[label] = analyse(trace, task, reference)
        if cfg.start_sweep:
            strikes = events["right"].heel_strikes
            results[label]["start_sweep"] = start_sweep(Path(run_dir), terrain, cfg, strikes, progress)
    return results, reference, float(walk.metadata.get("speed_m_s", float("nan")))


def gait_report(
    run_dir: Path, terrains: tuple[str, ...], cfg, out_dir: Path, progress: bool = True
) -> tuple[Path, dict]:
    """Roll one run's policy out on each terrain, analyse, and write the report to `out_dir`."""
    results, reference, speed = evaluate({t: (Path(run_dir), t) for t in terrains}, cfg, progress)
    pair = (("level", "rough"),) if {"level", "rough"} <= set(terrains) else ()
    roles = Roles(level="level", rough="rough", activation=pair, learning_runs={Path(run_dir).name: Path(run_dir)})
    header = _header(Path(run_dir).name, cfg)
    return write_report(results, reference, out_dir, header, roles, speed), results


def study_report(runs: dict[str, Path], cfg, out_dir: Path, progress: bool = True) -> tuple[Path, dict]:
    """The gait study in one report: each named policy ('walk-level', 'walk-rough', 'thesis', ...)
    on level and rough ground, so the transfer of the level policy (the thesis' experiment),
    the rough-trained policy and the thesis recipe stand side by side."""
    evaluations = {f"{name} on {t}": (path, t) for name, path in runs.items() for t in ("level", "rough")}
    results, reference, speed = evaluate(evaluations, cfg, progress)
    roles = Roles(
        level="walk-level on level" if "walk-level" in runs else None,
        rough="walk-rough on rough" if "walk-rough" in runs else None,
        transfer="walk-level on rough" if "walk-level" in runs else None,
        activation=tuple((f"{n} on level", f"{n} on rough") for n in runs),
        learning_runs=dict(runs),
    )
    header = _header("gait study", cfg)
    preamble = ["| policy | run |", "|---|---|", *(f"| {n} | `{Path(p).name}` |" for n, p in runs.items()), ""]
    return write_report(results, reference, out_dir, header, roles, speed, preamble), results
