import json

import imageio.v3 as iio
import numpy as np
import pytest

from biomimic.analysis.evaluate import evaluate
from biomimic.analysis.plots import plot_learning_curves
from biomimic.analysis.render import render
from biomimic.bodies import load_body
from biomimic.cli import main
from biomimic.learn.ppo import PPOConfig
from biomimic.learn.train import TrainConfig, train
from biomimic.motion import Motion
from biomimic.tasks import ImitationConfig


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    cfg = TrainConfig(
        task=ImitationConfig(num_envs=4, nthread=2),
        runs_dir=str(tmp_path_factory.mktemp("runs")),
        run_name="tiny",
        ppo=PPOConfig(total_steps=256, rollout_steps=16, width=32, blocks=1),
        progress=False,
    )
    return train(cfg)


def test_eval_metrics(run):
    result = evaluate(run, num_envs=3, episode_steps=40, progress=False)
    assert 0.0 <= result["success_rate"] <= 1.0
    assert 0.0 < result["frame_coverage"] <= 1.0
    assert 0 < result["episode_length_mean"] <= 40
    for key in (
        "joint_angle_error_deg",
        "joint_velocity_error_deg_s",
        "relative_site_error_cm",
        "mean_muscle_activation",
    ):
        assert result[key] >= 0.0
    assert 0.0 < result["mean_muscle_activation"] < 1.0
    assert result["mpjpe_mm"] == pytest.approx(10 * result["relative_site_error_cm"])


def test_eval_cli_writes_json(run, capsys):
    assert main(["eval", str(run), "--num-envs", "2", "--episode-steps", "10"]) == 0
    written = json.loads((run / "eval.json").read_text())
    assert written["episodes"] == 2 and "success_rate" in capsys.readouterr().out


def test_render_writes_a_video(run, tmp_path):
    out = render(run, tmp_path / "v.mp4", seconds=0.3, width=160, height=120, progress=False)
    frames = list(iio.imiter(out))
    assert len(frames) == 15  # 0.3 s at the default 50 frames per second
    assert frames[0].shape == (120, 160, 3)
    assert frames[0].std() > 5  # not a blank image


def test_render_starts_at_the_frame_asked_for(run, tmp_path, capsys):
    args = ["render", str(run), "--seconds", "0.1", "--width", "96", "--height", "64"]
    for frame in (0, 60):
        assert main([*args, "--out", str(tmp_path / f"f{frame}.mp4"), "--start-frame", str(frame)]) == 0
    first = [next(iter(iio.imiter(tmp_path / f"f{frame}.mp4"))).astype(float) for frame in (0, 60)]
    assert abs(first[0] - first[1]).mean() > 0.5  # another pose of the walk
    assert main([*args, "--out", str(tmp_path / "bad.mp4"), "--start-frame", "100000"]) == 2
    assert "starts must be" in capsys.readouterr().err and not (tmp_path / "bad.mp4").exists()


def test_learning_curve_png(run):
    out = plot_learning_curves(run)
    assert out.is_file() and out.read_bytes()[:4] == b"\x89PNG"


def test_the_video_colours_muscle_paths_by_activation():
    """MuJoCo draws a tendon in its own fixed colour; the video (and `biomimic view`) colour a
    muscle's path by its activation: red when fully active, blue at rest."""
    import mujoco
    import numpy as np

    from biomimic.analysis.muscle_colors import colour_muscles, muscle_tendons
    from biomimic.bodies import load_body

    model = load_body("legs22").model
    tendons, _ = muscle_tendons(model)
    assert len(tendons) == 22

    def tendon_rgba(level: float) -> np.ndarray:
        data = mujoco.MjData(model)
        data.act[:] = level
        colour_muscles(model, data.act)
        mujoco.mj_forward(model, data)
        scene = mujoco.MjvScene(model, maxgeom=4000)
        mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, mujoco.MjvCamera(), mujoco.mjtCatBit.mjCAT_ALL,
                               scene)  # fmt: skip
        return np.array([g.rgba for g in scene.geoms[: scene.ngeom] if g.objtype == mujoco.mjtObj.mjOBJ_TENDON])

    rest, active = tendon_rgba(0.0), tendon_rgba(1.0)
    assert len(rest) > 20 and len(rest) == len(active)
    assert (rest[:, 2] > rest[:, 0] + 0.5).all() and (active[:, 0] > active[:, 2] + 0.5).all()


def test_a_whole_clip_tracked_to_its_end_is_a_success(tmp_path):
    """A clip shorter than the evaluation's episode succeeds by reaching its end: a humanoid
    standing still for 1.3 s, held by an untrained policy acting around the reference."""
    body = load_body("humanoid")
    still = Motion.from_poses(body, np.tile(body.model.qpos0, (40, 1)), 30.0, {"name": "still"})
    task = ImitationConfig(
        body="humanoid", motion=str(still.save(tmp_path / "still.npz")), num_envs=2, nthread=1, action_mode="reference"
    )
    run = train(
        TrainConfig(
            task=task,
            runs_dir=str(tmp_path / "runs"),
            run_name="still",
            ppo=PPOConfig(total_steps=64, rollout_steps=16, width=32, blocks=1, init_log_std=-4.0),
            progress=False,
        )
    )
    result = evaluate(run, num_envs=2, episode_steps=300, progress=False, whole_clips=True)
    assert result["starts"] == "whole clips" and result["episode_length_mean"] == 40 - 1 - 10  # the lookahead
    assert result["success_rate"] == 1.0 and "mean_muscle_activation" not in result  # PD targets are not activations
    still = result["per_clip"].pop("still")
    assert result["per_clip"] == {} and still.pop("mpjpe_mm") == pytest.approx(result["mpjpe_mm"])  # the one clip
    assert still == {"episodes": 2, "success_rate": 1.0, "frame_coverage": 1.0}
    assert evaluate(run, num_envs=2, episode_steps=10, progress=False, whole_clips=True)["episode_length_mean"] == 10
    held_out = Motion.from_poses(body, np.tile(body.model.qpos0, (60, 1)), 30.0, {"name": "held_out"})
    path = str(held_out.save(tmp_path / "held_out.npz"))
    other = evaluate(run, num_envs=2, episode_steps=300, progress=False, whole_clips=True, motion=path)
    assert other["motion"] == path and list(other["per_clip"]) == ["held_out"]
    assert other["episode_length_mean"] == 60 - 1 - 10
    noisy = evaluate(run, num_envs=2, episode_steps=300, progress=False, whole_clips=True, start_noise=0.05)
    assert noisy["start_noise_rad"] == 0.05 and noisy["mpjpe_mm"] != pytest.approx(result["mpjpe_mm"], rel=1e-3)
