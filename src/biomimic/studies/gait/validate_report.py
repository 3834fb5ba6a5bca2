"""The Markdown report and plots of `biomimic validate` (`validate.validate` measures)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

SOURCES = ("policy", "reference")
JOINTS = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")


def _fmt(x, digits: int = 2) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{digits}f}"


def _range(r) -> str:
    return f"{r[0]:g}-{r[1]:g}"


def plot_curves(results: dict, out: Path) -> Path:
    """Angles with the normative band, vertical GRF, moments and powers: policy vs reference."""
    pct = np.linspace(0, 100, results["cycle_points"])
    fig, axes = plt.subplots(4, 3, figsize=(13, 13))
    for col, joint in enumerate(JOINTS):
        base = joint.removesuffix("_r")
        norm = results["normative_curves"].get(base)
        ax = axes[0, col]
        if norm:
            m, sd = np.array(norm["mean"]), np.array(norm["sd"])
            ax.fill_between(pct, m - sd, m + sd, color="0.85", label="normative ± SD")
            ax.plot(pct, m, color="0.4", lw=1)
        for src, style in zip(SOURCES, ("-", "--"), strict=True):
            for row, suffix in ((0, ""), (2, "_moment"), (3, "_power")):
                curve = results[src]["curves"].get(joint + suffix)
                if curve:
                    axes[row, col].plot(pct, curve, style, label=src)
        for row, unit in ((0, "deg"), (2, "N m/kg"), (3, "W/kg")):
            axes[row, col].set_title(
                f"{base} ({unit})" if row == 0 else f"{base} {('moment', 'power')[row - 2]} ({unit})"
            )
    for col, side in enumerate(("right", "left")):
        ax = axes[1, col]
        for src, style in zip(SOURCES, ("-", "--"), strict=True):
            curve = results[src]["curves"].get(f"grf_{side}")
            if curve:
                ax.plot(pct, curve, style, label=src)
        lo, hi = results["normative"]["ranges"]["grf_trough_bw"][0], results["normative"]["ranges"]["grf_peak_bw"][1]
        ax.axhspan(lo, hi, color="0.9")
        ax.set_title(f"vertical GRF, {side} foot (BW)")
    _timing_axis(results, axes[1, 2])
    for ax in axes.flat:
        ax.set_xlabel("% gait cycle")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def _timing_axis(results: dict, ax) -> None:
    """Normative on-spans (grey) and the policy's (blue) per right-leg muscle."""
    from biomimic.analysis.normative import MUSCLE_TIMING, timing_mask

    pct = np.linspace(0, 100, results["cycle_points"])
    timing = results["policy"].get("timing", {})
    for row, (muscle, spans) in enumerate(MUSCLE_TIMING.items()):
        name = f"{muscle}_r"
        ax.fill_between(pct, row - 0.4, row, where=timing_mask(spans), color="0.6", step="mid")
        if name in timing:
            on = np.asarray(timing[name]["on"]) >= 0.5
            ax.fill_between(pct, row, row + 0.4, where=on, color="tab:blue", step="mid")
    ax.set_yticks(range(len(MUSCLE_TIMING)), list(MUSCLE_TIMING))
    ax.set_title("muscle on: normative (grey) vs policy (blue)")


def _row(label: str, values: list, target: str) -> str:
    return f"| {label} | " + " | ".join(values) + f" | {target} |"


def write_report(results: dict, out_dir: Path) -> Path:
    ranges = results["normative"]["ranges"]
    p, r = results["policy"], results["reference"]
    plot_curves(results, out_dir / "validation.png")

    def both(get, digits=2):
        vals = []
        for src in (p, r):
            try:
                vals.append(_fmt(get(src), digits))
            except (KeyError, TypeError):
                vals.append("n/a")
        return vals

    lines = [
        f"# Gait validation: `{results['run']}`",
        "",
        f"Policy: {p['episodes']} episodes on level ground, {p['seconds']:.1f} s on average "
        "(cut where one fell, turned or stalled); "
        "reference: the walk it tracks (the bundled one unless trained with `--motion`), its ground force "
        "implied by its centre of mass. "
        f"Normative sagittal curves: {results['normative']['sagittal']}; muscle timing: "
        f"{results['normative']['timing']}. Written by `biomimic validate` (figures in validation.json).",
        "",
        "| figure | policy | reference | human |",
        "|---|---|---|---|",
        _row("speed (m/s)", both(lambda s: s["temporal"]["speed_m_s"]), "1.2-1.4"),
        _row("cadence (steps/min)", both(lambda s: s["temporal"]["cadence_steps_min"], 0), "100-120"),
        _row("stance (% cycle)", both(lambda s: s["temporal"]["stance_pct"], 1), _range(ranges["stance_pct"])),
        _row(
            "double support (% cycle)",
            both(lambda s: s["temporal"]["double_support_pct"], 1),
            _range(ranges["double_support_pct"]),
        ),
        _row("both feet < 0.5 BW (% cycle)", both(lambda s: s["grf"]["unloaded_pct"], 1), "0"),
    ]
    for side in ("right", "left"):
        lines += [
            _row(
                f"GRF first peak, {side} (BW)",
                both(lambda s, k=side: s["grf"][k]["first_peak_bw"]),
                _range(ranges["grf_peak_bw"]),
            ),
            _row(
                f"GRF second peak, {side} (BW)",
                both(lambda s, k=side: s["grf"][k]["second_peak_bw"]),
                _range(ranges["grf_peak_bw"]),
            ),
            _row(
                f"GRF mid-stance trough, {side} (BW)",
                both(lambda s, k=side: s["grf"][k]["trough_bw"]),
                _range(ranges["grf_trough_bw"]),
            ),
            _row(f"landings per stance, {side}", both(lambda s, k=side: s["grf"][k]["landings_per_stance"], 1), "1"),
        ]
    lines += [
        _row(
            "COP along the foot at 10/50/90 % stance, right",
            [" / ".join(_fmt(x) for x in s["grf"]["right"]["cop_progression_10_50_90"]) for s in (p, r)],
            "heel to toe (0 to 1)",
        ),
        _row("pelvis tilt range (deg)", both(lambda s: s["pelvis_tilt_range_deg"], 1), "about 3"),
        _row("root residual force (BW)", both(lambda s: s["residual_force_bw"], 3), "0 (dynamically consistent)"),
    ]
    for joint in JOINTS:
        lines += [
            _row(
                f"{joint} correlation with normative", both(lambda s, j=joint: s["joints"][j]["correlation"]), ">= 0.95"
            ),
            _row(f"{joint} RMSE to normative (deg)", both(lambda s, j=joint: s["joints"][j]["rmse_deg"], 1), ""),
            _row(f"{joint} within ±1 SD (%)", both(lambda s, j=joint: s["joints"][j]["within_1sd_pct"], 0), ""),
            _row(f"{joint} peak moment (N m/kg)", both(lambda s, j=joint: s["joints"][j]["peak_moment_n_m_kg"]), ""),
        ]
    lines += [
        _row("swing knee peak (deg)", both(lambda s: s["joints"]["knee_angle_r"]["swing_peak_deg"], 1), "55-70"),
        _row("swing knee peak at (% cycle)", both(lambda s: s["joints"]["knee_angle_r"]["swing_peak_pct"], 0), "70-78"),
        _row("muscle timing overlap (Jaccard, mean)", both(lambda s: s["timing_jaccard_mean"]), ">= 0.6"),
        _row(
            "cost of transport, gross (J/kg/m)",
            both(lambda s: s["metabolics"]["gross_j_kg_m"]),
            f"about {results['normative']['cost_of_transport_gross_j_kg_m']}",
        ),
        _row("cost of transport, muscles only (J/kg/m)", both(lambda s: s["metabolics"]["net_j_kg_m"]), ""),
        "",
        "![angles, ground force, muscle timing, moments and powers](validation.png)",
        "",
        "Policy against its reference (mean cycles; MuscleMimic's validation): ",
        "",
        "| joint | angle correlation | moment correlation |",
        "|---|---|---|",
        *(
            f"| {j} | {_fmt(c['angle_correlation'])} | {_fmt(c['moment_correlation'])} |"
            for j, c in p.get("against_reference", {}).items()
        ),
        "",
    ]
    if "timing" in p:
        lines += ["| right-leg muscle | mean activation | on/off overlap (Jaccard) |", "|---|---|---|"]
        for name, t in p["timing"].items():
            lines.append(f"| {name} | {_fmt(p['activation_mean'].get(name))} | {_fmt(t['jaccard'])} |")
        lines.append("")
    lines += [
        "Policy moments are by inverse dynamics; `id_vs_muscle_moment_correlation` in the JSON compares "
        "them with the muscles' own generalized force (a check of the pipeline). The metabolic cost "
        "covers the model's muscles only (Umberger et al. 2003) plus a 1.2 W/kg resting rate.",
        "",
    ]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
