"""`biomimic demo assist`: the shipped pair policy on the generated help-up clip, its evaluation
table (trained dynamics, a heavier recipient, the passive-supporter baseline) and a video."""

from __future__ import annotations

import json
from pathlib import Path

from biomimic.analysis.assist_eval import conditions, evaluate_condition, table
from biomimic.analysis.render import render
from biomimic.learn.train import load_run_config
from biomimic.runs import resolve_run

SHOWN = ("trained dynamics", "recipient mass x1.2", "passive supporter")


def assist_demo(policy: str, out: Path, episodes: int, video_seconds: float) -> tuple[dict, Path]:
    run = resolve_run(policy)
    trained = load_run_config(run).task.impairment
    every = conditions(trained)
    rows = {name: evaluate_condition(run, episodes, 1234, "latest.pt", 0.02, **every[name]) for name in SHOWN}
    result = {"run": str(run), "episodes": episodes, "conditions": rows}
    out.mkdir(parents=True, exist_ok=True)
    (out / "assist.json").write_text(json.dumps(result, indent=2))
    (out / "assist.md").write_text(table(result) + "\n")
    video = render(run, out / "assist.mp4", video_seconds, 480, 270, fps=15, progress=False)
    return result, video
