"""The measured-robot study: the source's conventions mapped to ours, and its --quick run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from studies.measured_robot import conventions


def test_source_conventions_map_to_ours():
    # source tube 1 = outermost (translation 0), 2 = middle (-17 mm), 3 = innermost (moving)
    Q = conventions.source_to_ours([[0.0, 0.2, -0.3]], [[0.0, -17.0, -104.3]])
    assert Q.tolist() == [[-0.3, 0.2, 0.0, pytest.approx(0.1043), pytest.approx(0.017), 0.0]]
    robot = conventions.nominal_robot()
    # each tube's tip at z = translation + length (data README) is our l = L - beta
    tips = np.array([t.length for t in robot.tubes]) - Q[0, 3:]
    assert tips == pytest.approx([-104.3e-3 + 0.2703938, -17e-3 + 0.167, 0.150])
    # the README's stiffness ratios: EI relative to the outermost tube 2/7, 1, 1; GJ = EI / (1 + 0.3)
    EI = np.array([t.bending_stiffness for t in robot.tubes])
    assert EI / EI[2] == pytest.approx([2 / 7, 1, 1], rel=1e-14)
    assert [t.torsional_stiffness / t.bending_stiffness for t in robot.tubes] == pytest.approx([1 / 1.3] * 3)
    data, time_s = conventions.read_source()
    assert len(data) == 914 and time_s[0] == 0
    assert np.abs(np.linalg.norm(data.tip_directions, axis=1) - 1).max() < 1e-12
    # every commanded row is a valid actuation of the nominal robot (the mapping's beta >= 0 and tip rules)
    from ctr_casadi.description.robot import invalid_actuations
    assert not invalid_actuations(data.actuations, robot).any()


def test_quick_run(tmp_path):
    from studies.measured_robot import run

    summary = run.main(["--quick", "--output", str(tmp_path), "--no-progress"])
    assert summary == json.loads((tmp_path / "summary.json").read_text())
    for name in ("calibrated_robot.toml", "tip_error_along_trajectory.png", "tips_three_views.png", "measured_robot.rrd"):
        assert (tmp_path / name).exists(), name
    before, after = summary["in_sample"]["before"], summary["in_sample"]["after"]
    # the nominal model's error on these rows is the README's figure (5.4 mm mean over all rows)
    assert 4.5 < before["mean"] < 6.5
    assert after["mean"] < before["mean"]  # the fit lowers the error it minimizes (sum of squares)
    assert set(summary["holdout_tip_error_mm"]) >= {"mean", "median", "p95", "max"}
    assert summary["calibration_time_s"] > 0
    assert summary["cosserat_gap"]["converged"] == summary["cosserat_gap"]["rows"]
    # the rotated joints' lags are on by default: fitted (>= 0, with a deviation) or held with a reason
    assert summary["joint_lag"] and set(run.LAG_FREE) <= set(summary["free"])
    calibration = summary["calibration"]
    for name in run.LAG_FREE:
        assert (name in calibration["free"] and calibration["parameters"][name] >= 0 and calibration["std"][name] > 0) \
            or name in calibration["held"], name
