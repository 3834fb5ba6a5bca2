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


def _smoothed(values: list[float]) -> list[float]:
    """A trailing mean over a 40th of the run: PPO's per-iteration figures are noisy."""
    k = max(1, len(values) // 40)
    return [sum(values[max(0, i - k) : i + 1]) / len(values[max(0, i - k) : i + 1]) for i in range(len(values))]


def _curves(curves: dict[str, dict[str, list[float]]], title: str, out: Path) -> Path:
    """Each run's curves (label -> metrics) in one 2x2 figure of the panels its metrics have."""
    panels = PAIR_PANELS if all("mpjpe_mm" in m for m in curves.values()) else TRACKING_PANELS
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for ax, (key, name) in zip(axes.flat, panels, strict=True):
        for i, (label, m) in enumerate(curves.items()):
            steps = [s / 1e6 for s in m["step"]]
            if len(curves) == 1:
                ax.plot(steps, m[key], lw=0.8, alpha=0.35, color="C0")
            ax.plot(steps, _smoothed(m[key]), lw=2, color=f"C{i}", label=label)
        ax.set_title(name)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("environment steps (millions)")
    if len(curves) > 1:
        axes.flat[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_learning_curves(run_dir: Path, out: Path | None = None) -> Path:
    return _curves({"": read_metrics(run_dir)}, f"{Path(run_dir).name}: learning curves",
                   Path(out or Path(run_dir) / "learning_curves.png"))  # fmt: skip


def plot_runs_together(run_dirs: dict[str, Path], out: Path, title: str) -> Path:
    """Several runs' smoothed curves on shared axes (an ablation's arms), one colour each."""
    return _curves({label: read_metrics(d) for label, d in run_dirs.items()}, title, out)
