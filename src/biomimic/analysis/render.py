"""Offscreen MP4 of a policy tracking its reference, the reference drawn as a blue ghost beside it."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # headless CPU rendering (Mesa); must precede mujoco's GL setup

import imageio.v2 as imageio  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from biomimic.analysis.policy import load_policy  # noqa: E402


def render(
    run_dir: Path,
    out: Path,
    seconds: float = 6.0,
    width: int = 960,
    height: int = 540,
    ghost_offset: float = 1.0,
    seed: int = 0,
    checkpoint: str = "latest.pt",
    progress: bool = True,
) -> Path:
    steps = int(seconds * 100)
    _, task, ppo = load_policy(Path(run_dir), 1, steps, seed, checkpoint)
    model = task.body.model
    renderer = mujoco.Renderer(model, height, width)
    ref_data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.azimuth, camera.elevation = 4.0, 90.0, -12.0
    option, perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fps = int(round(1.0 / task.dt))
    obs = task.reset()
    with imageio.get_writer(out, fps=fps, codec="libx264", quality=7, macro_block_size=8) as writer:
        for _ in tqdm(range(steps), desc="render", disable=not progress):
            sim_data = task.sim.batch.get_data(0)
            frame = task.ref.at(task.start + task.t)
            ref_data.qpos[:] = frame.qpos[0].numpy()
            if task.free_root:
                ref_data.qpos[1] += ghost_offset
            mujoco.mj_kinematics(model, ref_data)
            camera.lookat[:] = (
                sim_data.qpos[:3] + np.array([0.0, ghost_offset / 2, -0.2]) if task.free_root else np.zeros(3)
            )
            renderer.update_scene(sim_data, camera=camera)
            scene = renderer.scene
            first = scene.ngeom
            mujoco.mjv_addGeoms(model, ref_data, option, perturb, mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
            for i in range(first, scene.ngeom):
                scene.geoms[i].rgba[:] = (0.35, 0.6, 1.0, 0.45)
            writer.append_data(renderer.render())
            obs, _, terminated, truncated, _ = task.step(ppo.act_deterministic(obs))
    renderer.close()
    return out
