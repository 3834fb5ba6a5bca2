"""Gait-event detection, cycle normalization, RMSE and work against hand-made signals."""

import numpy as np
import pytest

from biomimic.analysis.gait import (
    cycle_curves,
    cycles,
    detect_events,
    joint_work,
    normalize_cycle,
    rmse,
    spatiotemporal,
)

DT = 0.01


def _stance_force(T=400, period=100, stance=60, first=10, peak=700.0):
    """A foot loaded for `stance` of every `period` frames, starting at `first`."""
    f = np.zeros(T)
    for start in range(first, T, period):
        f[start : start + stance] = peak
    return f


def test_events_of_a_clean_square_wave():
    ev = detect_events(_stance_force(), DT)
    np.testing.assert_array_equal(ev.heel_strikes, [10, 110, 210, 310])
    np.testing.assert_array_equal(ev.toe_offs, [70, 170, 270, 370])
    assert cycles(ev.heel_strikes) == [(10, 110), (110, 210), (210, 310)]


def test_hysteresis_and_debounce():
    f = _stance_force()
    rng = np.random.default_rng(0)
    f[70:90] = 15.0 + rng.uniform(-6, 6, 20)  # swing force chattering around the 20 N threshold
    f[130:134] = 0.0  # a 40 ms bounce in the middle of stance
    ev = detect_events(f, DT)
    np.testing.assert_array_equal(ev.heel_strikes, [10, 110, 210, 310])
    # The first toe off moves to where the chatter ends below the off threshold (or stays at 70).
    assert ev.toe_offs[1:].tolist() == [170, 270, 370]
    assert 70 <= ev.toe_offs[0] <= 90


def test_foot_in_contact_at_the_start_has_no_heel_strike_there():
    ev = detect_events(_stance_force(first=0), DT)
    assert ev.heel_strikes[0] == 100 and ev.toe_offs[0] == 60


def test_cycle_normalization_of_a_known_curve():
    t = np.arange(0, 400)
    signal = 10 * np.sin(2 * np.pi * (t - 10) / 100)  # one period per cycle, phase 0 at heel strike
    curves = cycle_curves(signal, np.array([10, 110, 210, 310]))
    assert curves.shape == (3, 101)
    expected = 10 * np.sin(2 * np.pi * np.linspace(0, 1, 101))
    np.testing.assert_allclose(curves, np.broadcast_to(expected, (3, 101)), atol=0.02)
    # Cycles of different lengths map onto the same 0-100 % axis.
    short = normalize_cycle(np.linspace(0, 1, 51), 0, 50)
    np.testing.assert_allclose(short, np.linspace(0, 1, 101), atol=1e-12)


def test_rmse_and_work():
    a = np.zeros(101)
    assert rmse(a, a + 3.0) == pytest.approx(3.0)
    assert rmse(a, np.where(np.arange(101) % 2, 2.0, -2.0)) == pytest.approx(2.0)
    t = np.arange(100) * DT
    omega = np.where(t < 0.5, 2.0, -1.0)  # rad/s
    pos, neg = joint_work(np.full(100, 10.0), omega, DT)  # 10 N m throughout
    assert pos == pytest.approx(10.0) and neg == pytest.approx(-5.0)


def test_spatiotemporal_of_a_known_walk():
    T = 400
    x = 1.2 * np.arange(T) * DT  # 1.2 m/s straight ahead
    root = np.stack([x, np.zeros(T)], axis=1)
    right = detect_events(_stance_force(first=10), DT)
    left = detect_events(_stance_force(first=60), DT)
    st = spatiotemporal(root, {"right": right, "left": left}, DT)
    assert st.speed_m_s == pytest.approx(1.2)
    assert st.stride_length_m == pytest.approx(1.2)  # 1 s per stride
    assert st.cadence_steps_min == pytest.approx(120.0)
    assert st.stance_fraction == pytest.approx(0.6)
    assert st.cycles == 3 + 3  # heel strikes at 10..310 and 60..360


def test_cycle_phase_of_start_frames():
    from biomimic.studies.gait.evaluate import cycle_phase_pct

    strikes = np.array([10, 110, 210, 310])
    phases = cycle_phase_pct(np.array([10, 60, 109, 5, 235]), strikes)
    np.testing.assert_allclose(phases, [0.0, 50.0, 99.0, 95.0, 25.0])


def test_a_start_sweep_needs_starts_and_time(tmp_path):
    from biomimic.errors import ConfigError
    from biomimic.studies.gait.evaluate import GaitEvalConfig, start_sweep

    for bad in (GaitEvalConfig(start_sweep=-4), GaitEvalConfig(start_sweep=4, sweep_seconds=0.0)):
        with pytest.raises(ConfigError, match="start sweep"):
            start_sweep(tmp_path, "level", bad, np.array([0, 100]))
