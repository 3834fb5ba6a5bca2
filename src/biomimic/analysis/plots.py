"""Learning curves from a run's metrics.csv."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from biomimic import runs  # noqa: E402
from biomimic.errors import CheckpointError  # noqa: E402


def read_metrics(run_dir: Path) -> dict[str, list[float]]:
    rows = [r for r in runs.read_metrics(run_dir) if None not in r.values()]  # not a torn last row
    if not rows:
        raise CheckpointError(f"{run_dir}: {runs.METRICS} has no complete row yet")
    return {key: [float(r[key]) for r in rows] for key in rows[0]}


TRACKING_PANELS = (
    ("episode_length", "mean episode length (control steps)"),
    ("step_reward", "mean tracking reward per step"),
    ("joint_error_deg", "joint angle error (deg)"),
    ("site_error_cm", "relative site error (cm)"),
)
PAIR_PANELS = (  # an assistive pair's run (tasks/assist.py)
    ("episode_length", "mean episode length (control steps)"),
    ("success_rate", "episodes reaching the clip's end"),
    ("mpjpe_mm", "MPJPE, both people (mm)"),
    ("recipient_root_height", "recipient pelvis height (m)"),
)


def plot_learning_curves(run_dir: Path, out: Path | None = None) -> Path:
    m = read_metrics(run_dir)
    steps = [s / 1e6 for s in m["step"]]
    panels = PAIR_PANELS if "mpjpe_mm" in m else TRACKING_PANELS
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for ax, (key, title) in zip(axes.flat, panels, strict=True):
        ax.plot(steps, m[key], lw=0.8, alpha=0.35, color="C0")
        k = max(1, len(steps) // 40)
        smooth = [sum(m[key][max(0, i - k) : i + 1]) / len(m[key][max(0, i - k) : i + 1]) for i in range(len(steps))]
        ax.plot(steps, smooth, lw=2, color="C0")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("environment steps (millions)")
    fig.suptitle(f"{Path(run_dir).name}: learning curves")
    fig.tight_layout()
    out = Path(out or Path(run_dir) / "learning_curves.png")
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
