"""Retargeting throughput: IK frames per second on one core against raw MuJoCo kinematics on the
same model, and dataset throughput with 1 vs several worker processes, all in one run.

Clips are generated walk variations written as C3D markers (positions only), so the work is
what a real marker clip costs: resampling, calibration, two IK passes, contact fixes, quality.
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np


@dataclass
class RetargetBenchConfig:
    body: str = "myofullbody"
    clips: int = 4
    seconds: float = 2.0
    """Length of each generated clip (s)."""
    workers: tuple[int, ...] = (1, 2)
    out: str = ""
    """Optional CSV path for the results."""


def _kinematics_rate(model: mujoco.MjModel, qpos: np.ndarray, seconds: float = 2.0) -> float:
    """Raw MuJoCo: forward kinematics + site Jacobians (what one IK iteration must at least do)."""
    data = mujoco.MjData(model)
    jac = np.zeros((3, model.nv))
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        data.qpos[:] = qpos[n % len(qpos)]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for s in range(min(model.nsite, 17)):
            mujoco.mj_jacSite(model, data, jac, None, s)
        n += 1
    return n / (time.perf_counter() - start)


def run_retarget_benchmark(cfg: RetargetBenchConfig) -> list[dict]:
    from biomimic.bodies import load_body
    from biomimic.motion.c3d import load_c3d
    from biomimic.motion.dataset import DatasetConfig, retarget_dataset
    from biomimic.motion.retarget import Retargeter
    from biomimic.motion.synthetic import write_clips

    body = load_body(cfg.body)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "clips"
        paths = write_clips(src, cfg.body, cfg.clips, cfg.seconds, 100.0)
        # One core: IK on the first clip, then raw kinematics on the poses it produced.
        markers = load_c3d(paths[0])
        retargeter = Retargeter(body)
        start = time.perf_counter()
        motion = retargeter.retarget(markers)
        ik_fps = motion.num_frames / (time.perf_counter() - start)
        raw = _kinematics_rate(body.model, motion.qpos)
        rows.append(
            {"measure": "ik_frames_per_s_1core", "value": ik_fps, "raw_kinematics_per_s": raw, "ratio": ik_fps / raw}
        )
        frames = cfg.clips * motion.num_frames
        base = None
        for w in cfg.workers:
            start = time.perf_counter()
            retarget_dataset(src, Path(tmp) / f"out{w}", DatasetConfig(body=cfg.body, workers=w), progress=False)
            elapsed = time.perf_counter() - start
            rate = frames / elapsed
            base = base or rate
            rows.append(
                {
                    "measure": f"dataset_frames_per_s_{w}_workers",
                    "value": rate,
                    "clips_per_min": 60 * cfg.clips / elapsed,
                    "ratio": rate / base,
                }
            )
    rows = [{"body": cfg.body, "cores": os.cpu_count(), **r} for r in rows]
    for r in rows:
        extra = ", ".join(f"{k} {v:.3g}" for k, v in r.items() if k not in ("body", "cores", "measure", "value"))
        print(f"{r['body']:12s} {r['measure']:34s} {r['value']:9.1f}   ({extra})")
    return rows
