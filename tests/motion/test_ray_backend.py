"""`biomimic retarget --backend ray` on a local Ray instance the test starts (two worker CPUs):
the same Motions, cache and summary as the process pool; a dead worker is that clip's error."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from biomimic.motion import Motion
from biomimic.motion.dataset import DatasetConfig, retarget_dataset
from biomimic.motion.synthetic import write_clips

RAY = {"backend": "ray", "workers": 2}


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("clips")
    write_clips(root / "walks", "legs22", 3, seconds=0.4, fps=100.0)
    (root / "junk.c3d").write_bytes(b"\x00" * 64)  # a failed clip goes through the same path
    return root


def _summary(out: Path) -> dict:
    return {
        r["clip"]: {k: v for k, v in r.items() if k != "status"}
        for r in json.loads((out / "summary.json").read_text())["rows"]
    }


def test_ray_converts_what_the_process_pool_converts(clips, tmp_path):
    pool, ray = tmp_path / "pool", tmp_path / "ray"
    pool_rows = retarget_dataset(clips, pool, DatasetConfig(workers=2), progress=False)
    ray_rows = retarget_dataset(clips, ray, DatasetConfig(**RAY), progress=False)
    assert [r["status"] for r in ray_rows] == [r["status"] for r in pool_rows] == ["error", "done", "done", "done"]
    assert _summary(ray) == _summary(pool)
    for row in pool_rows[1:]:
        a, b = Motion.load(pool / row["file"]), Motion.load(ray / row["file"])
        np.testing.assert_array_equal(a.qpos, b.qpos)
    records = sorted(p.relative_to(pool) for p in (pool / ".cache").rglob("*.json"))
    assert records == sorted(p.relative_to(ray) for p in (ray / ".cache").rglob("*.json")) and len(records) == 3
    for rel in records:  # the same cache keys: a library made with one backend is resumed by the other
        assert json.loads((pool / rel).read_text())["key"] == json.loads((ray / rel).read_text())["key"]
    assert [r["status"] for r in retarget_dataset(clips, pool, DatasetConfig(**RAY), progress=False)] == [
        "error", "cached", "cached", "cached",
    ]  # fmt: skip
    assert (ray / "library.json").read_text() == (pool / "library.json").read_text()


def test_a_ray_worker_that_dies_is_a_failed_clip(clips, tmp_path):
    out = tmp_path / "lib"
    env = dict(os.environ, BIOMIMIC_CRASH_AT="motion_tmp")  # every worker dies at its first save
    cli = [sys.executable, "-m", "biomimic.cli", "retarget", str(clips / "walks"), "--out", str(out),
           "--backend", "ray", "--workers", "2"]  # fmt: skip
    result = subprocess.run(cli, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 1, result.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["error"] == 3 and all("worker process died" in r["error"] for r in summary["rows"])
    assert not list(out.rglob("*.npz"))
