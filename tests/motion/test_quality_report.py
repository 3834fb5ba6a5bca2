"""The report's contact figures on clips whose truth is known (issue 16 items 4 and 13): skate
measured over a stance band with its sample count, a jump's flight not called floating."""

import numpy as np
import pytest

from biomimic.bodies import load_body
from biomimic.motion.library import load_motion
from biomimic.motion.motion import Motion
from biomimic.motion.quality import GRAVITY, foot_heights, retarget_quality
from biomimic.motion.synthetic import site_markers


def _report(body, qpos: np.ndarray, fps: float) -> dict:
    motion = Motion.from_poses(body, qpos, fps, {})
    targets = site_markers(body, motion, with_rotations=False)
    names = [n for n, _ in body.info.mimic_sites]
    return retarget_quality(
        body.model, qpos, fps, motion.site_pos, targets, names, forward_axis=body.info.forward_axis
    ).as_dict()


def _walk(name: str, frames: int) -> tuple:
    body = load_body(name)
    walk = load_motion("walk", name).resample(body.control_hz, body.model)
    return body, walk.qpos[:frames].copy(), walk.fps


@pytest.mark.parametrize("name", ["legs22", "myofullbody"])
def test_skate_is_measured_on_feet_that_hover_a_few_millimetres(name):
    """The walk lifted 6 mm (as retargeted soles on some models sit) still has its stance samples,
    and its planted feet measure as planted; the same walk with the body carried 1.6 times as far
    skates at about 0.6 of the walking speed. A 3 mm contact test saw almost no samples here."""
    body, qpos, fps = _walk(name, 100)
    qpos[:, 2] += 0.006 - foot_heights(body.model, qpos).min()
    planted = _report(body, qpos, fps)
    assert planted["foot_skate_samples"] > 0.4 * len(qpos)
    assert planted["foot_skate_m_s"] < 0.1
    skating = qpos.copy()
    travel = qpos[:, :2] - qpos[:1, :2]
    skating[:, :2] = qpos[:1, :2] + 1.6 * travel
    speed = np.linalg.norm(travel[-1]) / ((len(qpos) - 1) / fps)
    slid = _report(body, skating, fps)
    assert slid["foot_skate_samples"] > 0.4 * len(qpos)
    assert slid["foot_skate_m_s"] == pytest.approx(0.6 * speed, rel=0.35)
    assert slid["flagged"] and any(r.startswith("foot_skate_m_s") for r in slid["reasons"])


def test_a_jump_is_flight_and_a_hovering_clip_is_floating():
    body = load_body("legs22")
    fps = body.control_hz
    qpos = np.tile(body.model.qpos0, (120, 1))
    qpos[:, 2] -= foot_heights(body.model, qpos[:1]).min()
    t = np.arange(40) / fps
    jump = qpos.copy()
    jump[40:80, 2] += 2.0 * t - 0.5 * GRAVITY * t**2 + 0.01  # 20 cm high, 0.4 s in the air
    q = _report(body, jump, fps)
    assert 30 <= q["flight_frames"] <= 40
    assert q["max_floating_m"] < 0.01 and not any(r.startswith("max_floating_m") for r in q["reasons"])
    hover = qpos.copy()
    hover[:, 2] += 0.15
    q = _report(body, hover, fps)
    assert q["flight_frames"] == 0 and q["max_floating_m"] == pytest.approx(0.15, abs=0.005)
    assert any(r.startswith("max_floating_m") for r in q["reasons"])
