"""Pick a run's best checkpoint by one evaluation of each.

A tracking policy's deterministic quality can swing by tens of points between checkpoints a few
hundred thousand steps apart, so the last one is not necessarily the one to ship. Picking by an
evaluation biases that evaluation upwards: report the picked checkpoint with another seed.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from biomimic.analysis.evaluate import evaluate
from biomimic.errors import ConfigError
from biomimic.learn.train import load_run_config
from biomimic.runs import LATEST
from biomimic.tasks.recipes import AssistConfig


def candidates(run_dir: Path, pattern: str = "*.pt") -> list[str]:
    """The run's checkpoint files matching `pattern`, oldest first (`latest.pt` is a copy of the
    newest step file, so it is left out)."""
    found = [p for p in (Path(run_dir) / "checkpoints").glob(pattern) if p.name != LATEST]
    if not found:
        raise ConfigError(f"{run_dir}: no checkpoint matches {pattern!r} in {Path(run_dir) / 'checkpoints'}")
    return [p.name for p in sorted(found, key=lambda p: (checkpoint_step(p.name), p.name))]


def checkpoint_step(name: str) -> int:
    """The step a checkpoint file's name carries (`step_0000081920.pt`, `kept_step_...`)."""
    found = re.search(r"(\d+)\.pt$", name)
    return int(found.group(1)) if found else -1


def _score(row: dict) -> tuple[float, float]:
    """Higher success first, then lower MPJPE (a NaN error ranks last)."""
    mpjpe = row["mpjpe_mm"]
    return (-row["success_rate"], math.inf if math.isnan(mpjpe) else mpjpe)


def pick_checkpoint(run_dir: Path, pattern: str = "*.pt", progress: bool = True, **evaluation) -> dict:
    """Evaluate every checkpoint of `candidates` with the same `evaluation` (the keyword
    arguments of `evaluate`) and rank them. The result's `best` is the first of `ranked`."""
    run_dir = Path(run_dir)
    if isinstance(load_run_config(run_dir).task, AssistConfig):
        raise ConfigError(f"{run_dir} is a pair run: rank its checkpoints with `biomimic eval --checkpoint` each")
    rows = []
    for name in candidates(run_dir, pattern):
        result = evaluate(run_dir, checkpoint=name, progress=progress, **evaluation)
        rows.append({"checkpoint": name, "step": checkpoint_step(name), "success_rate": result["success_rate"],
                     "mpjpe_mm": result["mpjpe_mm"]})  # fmt: skip
    ranked = sorted(rows, key=_score)
    return {"run": str(run_dir), "pattern": pattern, "evaluation": evaluation, "best": ranked[0]["checkpoint"],
            "ranked": ranked}  # fmt: skip


def table(result: dict) -> str:
    lines = ["| checkpoint | step | success | MPJPE (mm) |", "|---|---|---|---|"]
    for row in result["ranked"]:
        lines.append(f"| {row['checkpoint']} | {row['step']:,} | {100 * row['success_rate']:.0f} % "
                     f"| {row['mpjpe_mm']:.1f} |")  # fmt: skip
    return "\n".join(lines)
