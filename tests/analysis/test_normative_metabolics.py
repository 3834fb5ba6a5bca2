"""Normative curves and timing, and the muscle energy model, against their published numbers."""

import numpy as np
import pytest

from biomimic.analysis.metabolics import UmbergerParams, cost_of_transport, metabolic_power, muscle_geometry
from biomimic.analysis.normative import _SAGITTAL_KEYS, load_normative_csv, sagittal_normative, timing_mask
from biomimic.bodies.scene import load_body
from biomimic.errors import MotionFormatError


def test_normative_curves_pass_through_their_key_values_as_turning_points():
    curves = sagittal_normative()
    for joint, (keys, _) in _SAGITTAL_KEYS.items():
        c = curves[joint].mean
        assert c[0] == pytest.approx(c[-1])  # a cycle
        for pct, deg in keys:
            assert c[int(pct)] == pytest.approx(deg, abs=1e-9)
        values = [deg for _, deg in keys]
        assert c.max() == pytest.approx(max(values), abs=1e-9)  # no overshoot past the published peaks
        assert c.min() == pytest.approx(min(values), abs=1e-9)
    knee = curves["knee_angle"].mean
    assert 70 <= int(np.argmax(knee)) <= 75  # the swing peak where walking has it


def test_timing_spans_wrap_through_heel_strike():
    on = timing_mask(((90, 10),))
    assert on[0] and on[95] and on[5] and not on[50]
    assert timing_mask(((20, 40),)).sum() == 21


def test_a_labs_normative_csv_is_read_and_a_bad_one_named(tmp_path):
    good = tmp_path / "norm.csv"
    good.write_text("percent,knee_angle_mean,knee_angle_sd\n0,5,3\n50,10,3\n100,5,3\n")
    curves = load_normative_csv(good)
    assert curves["knee_angle"].mean[50] == pytest.approx(10.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("percent,knee\n0,oops\n")
    with pytest.raises(MotionFormatError, match="JOINT_mean"):
        load_normative_csv(bad)


def test_umberger_heat_rates_match_the_model():
    l0, mass = np.array([0.1]), np.array([1.0])
    zero, half = np.zeros((1, 1)), np.full((1, 1), 0.5)
    p = UmbergerParams()
    h_am = 1.28 * 50 + 25
    # isometric: activation-maintenance heat only, scaled by a^0.6 and S = 1.5
    assert metabolic_power(half, zero, zero, l0, mass)[0, 0] == pytest.approx(1.5 * h_am * 0.5**0.6)
    # at rest: the floor of 1 W/kg
    assert metabolic_power(zero, zero, zero, l0, mass)[0, 0] == pytest.approx(p.min_heat_w_kg)
    # shortening at 1 L0/s under 100 N: shortening heat (by a^2) and 10 W of work on top
    shortening = metabolic_power(half, np.full((1, 1), -0.1), np.full((1, 1), -100.0), l0, mass)
    heat_sl = 100 / p.vmax_slow * 0.5 + 153 / p.vmax_fast * 0.5
    assert shortening[0, 0] == pytest.approx(1.5 * (h_am * 0.5**0.6 + heat_sl * 0.25) + 10.0)
    # lengthening: 4 x the slow fibres' coefficient (by a), 10 W of negative work
    lengthening = metabolic_power(half, np.full((1, 1), 0.1), np.full((1, 1), -100.0), l0, mass)
    assert lengthening[0, 0] == pytest.approx(1.5 * (h_am * 0.5**0.6 + 4 * 100 / p.vmax_slow * 0.5) - 10.0)


def test_muscle_mass_of_the_leg_model_is_anatomically_sized():
    l0, mass = muscle_geometry(load_body("legs22").model)
    assert np.all((l0 > 0.02) & (l0 < 0.5))
    assert 20.0 < mass.sum() < 60.0  # both legs' muscles of a 78 kg model, lumped into 22


def test_cost_of_transport_divides_power_by_weight_and_speed():
    cot = cost_of_transport(np.full((10, 2), 100.0), body_mass=80.0, speed_m_s=1.25)
    assert cot["net_j_kg_m"] == pytest.approx(2.0)
    assert cot["gross_j_kg_m"] == pytest.approx(2.0 + 1.2 / 1.25)
