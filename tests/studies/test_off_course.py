"""An episode that turns away or stops walking has failed, as a fall has (issue 15, item 4)."""

import numpy as np
import pytest

from biomimic.studies.gait.evaluate import GaitEvalConfig, off_course

DT, FORWARD = 0.01, (0.0, -1.0, 0.0)  # legs22 faces -y in its own frame


def _yaw_quat(deg: np.ndarray) -> np.ndarray:
    """Quaternions that turn legs22's forward axis to `deg` from +x (its walking direction)."""
    half = np.radians(np.asarray(deg) + 90.0) / 2  # the body's -y onto +x is a +90 deg yaw
    return np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], axis=-1)


def test_walking_straight_at_speed_is_on_course():
    T = 600
    xy = np.stack([np.arange(T) * DT * 1.25, np.zeros(T)], axis=-1)[:, None]
    assert off_course(xy, _yaw_quat(np.zeros((T, 1))), FORWARD, DT, 1.25, GaitEvalConfig()) == [(-1, "")]


def test_turning_round_or_marking_time_fails_where_it_starts():
    T = 600
    x = np.arange(T) * DT * 1.25
    turned = np.where(np.arange(T) < 200, 0.0, 120.0)  # turns round at frame 200 but keeps its speed along x
    stalled_x = np.minimum(x, x[300])  # stops at frame 300
    xy = np.stack([np.stack([x, stalled_x], axis=1), np.zeros((T, 2))], axis=-1)
    quats = _yaw_quat(np.stack([turned, np.zeros(T)], axis=1))
    result = off_course(xy, quats, FORWARD, DT, 1.25, GaitEvalConfig())
    assert result[0] == (200, "heading")
    frame, cause = result[1]
    assert cause == "slow" and 300 < frame < 300 + 200  # within the 2 s window of stopping
    lenient = GaitEvalConfig(max_heading_deg=150.0, min_speed_fraction=0.0)
    assert off_course(xy, quats, FORWARD, DT, 1.25, lenient) == [(-1, ""), (-1, "")]


def test_a_reference_walk_without_heel_strikes_is_named(monkeypatch):
    """A bundled walk whose swing foot never rises 5 mm has no cycles to cut: the study says so
    instead of failing on an empty index."""
    import dataclasses

    from biomimic.bodies import load_body
    from biomimic.errors import ConfigError
    from biomimic.motion.library import load_motion
    from biomimic.studies.gait import evaluate

    walk = load_motion("walk", "legs22")
    qpos = walk.qpos.copy()
    qpos[:, 2] -= 0.03  # every foot point below the 5 mm contact height
    monkeypatch.setattr(evaluate, "load_motion", lambda name, body: dataclasses.replace(walk, qpos=qpos))
    with pytest.raises(ConfigError, match="0 right heel strikes by foot height"):
        evaluate.reference_events("legs22", load_body("legs22").model)


def test_the_gait_reference_is_the_walk_the_run_tracks(tmp_path):
    """A run trained on its own walk file (`train-gait --motion`) is compared with that file:
    the same broken walk, saved to a file, is read and named as the reference."""
    import dataclasses

    from biomimic.bodies import load_body
    from biomimic.errors import ConfigError
    from biomimic.motion.library import load_motion
    from biomimic.studies.gait import evaluate

    model = load_body("legs22").model
    walk = load_motion("walk", "legs22")
    _, events = evaluate.reference_events("legs22", model, "walk")
    assert len(events["right"].heel_strikes) >= 2
    sunk = tmp_path / "sunk_walk.npz"
    dataclasses.replace(walk, qpos=walk.qpos - np.pad([0.0, 0.0, 0.03], (0, walk.qpos.shape[1] - 3))).save(sunk)
    with pytest.raises(ConfigError, match="reference walk .*sunk_walk.npz has 0 right heel strikes"):
        evaluate.reference_events("legs22", model, str(sunk))
