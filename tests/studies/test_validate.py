"""`biomimic validate` end to end on the shipped walk-level policy (one short episode)."""

import json

import numpy as np
import pytest

from biomimic.analysis.normative import MUSCLE_TIMING
from biomimic.cli import main
from biomimic.runs import shipped_policy
from biomimic.studies.gait.validate import ValidateConfig, validate


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("validation")
    return validate(shipped_policy("walk-level"), out, ValidateConfig(episodes=1, seconds=4.0), progress=False), out


def test_validation_writes_a_report_plots_and_json(results):
    r, out = results
    assert (out / "validation.png").stat().st_size > 20_000
    report = (out / "report.md").read_text()
    assert "GRF mid-stance trough, right" in report and "muscle timing overlap" in report
    saved = json.loads((out / "validation.json").read_text())
    assert saved["policy"]["episodes"] == 1 and "reference" in saved


def test_policy_kinetics_are_consistent_with_its_own_physics(results):
    """Inverse dynamics of the simulated walk, with its contact forces, returns the muscles'
    own moments and leaves no force at the free root: the pipeline is exact where the truth is known."""
    p = results[0]["policy"]
    for joint, row in p["joints"].items():
        assert row["id_vs_muscle_moment_correlation"] > 0.99, joint
    assert p["residual_force_bw"] < 1e-3
    # it tracks its reference: MuscleMimic reports about 0.9 joint-angle correlation for walking
    assert p["against_reference"]["knee_angle_r"]["angle_correlation"] > 0.9
    # its walk carries its weight: mean vertical force over whole cycles is about one body weight
    assert 0.9 < np.mean(p["curves"]["grf_right"]) + np.mean(p["curves"]["grf_left"]) < 1.1


def test_figures_are_measured_not_defaults(results):
    r = results[0]
    for source in ("policy", "reference"):
        s = r[source]
        assert 1.0 < s["temporal"]["speed_m_s"] < 1.6
        assert 50 < s["temporal"]["stance_pct"] < 95
        for side in ("right", "left"):
            assert s["grf"][side]["first_peak_bw"] > s["grf"][side]["trough_bw"] >= 0
        knee = s["joints"]["knee_angle_r"]
        assert 40 < knee["swing_peak_deg"] < 80 and knee["correlation"] > 0.8
    m = r["policy"]["metabolics"]
    assert m["gross_j_kg_m"] > m["net_j_kg_m"] > 0
    assert set(r["policy"]["timing"]) <= {f"{k}_r" for k in MUSCLE_TIMING}
    assert 0 <= r["policy"]["timing_jaccard_mean"] <= 1


def test_a_bad_normative_file_stops_before_the_work(tmp_path, capsys):
    bad = tmp_path / "norm.csv"
    bad.write_text("percent;knee\n")
    out = tmp_path / "out"
    assert main(["validate", "walk-level", "--normative", str(bad), "--out", str(out), "--episodes", "1"]) == 2
    assert "JOINT_mean" in capsys.readouterr().err
    assert not (out / "report.md").exists()
