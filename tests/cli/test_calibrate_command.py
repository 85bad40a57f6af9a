"""ctr-casadi calibrate / predict on synthetic measurements (tests/calibrate/synthetic.py)."""

from __future__ import annotations

import csv

import numpy as np

import ctr_casadi as cc
from ctr_casadi.calibrate import write_measured_tips
from ctr_casadi.cli import main
from tests.calibrate import synthetic


def test_calibrate_then_predict_reproduces_the_measurements(tmp_path, capsys):
    data, result = synthetic.noisy_fit()
    write_measured_tips(tmp_path / "tips.csv", data)
    code = main(["calibrate", "table5", str(tmp_path / "tips.csv"), "-o", str(tmp_path / "cal.toml"),
                 "--free", *synthetic.FREE])
    assert code == 0
    robot = cc.Robot.from_file(tmp_path / "cal.toml")
    assert robot.calibration.alpha_offset == result.robot.calibration.alpha_offset  # the library's fit, written
    assert main(["predict", str(tmp_path / "cal.toml"), str(tmp_path / "tips.csv"), "-o", str(tmp_path / "pred.csv")]) == 0
    with (tmp_path / "pred.csv").open() as handle:
        tips = np.array([[float(v) for v in row.values()] for row in csv.DictReader(handle)])
    assert np.abs(tips - (data.tip_positions + result.residuals)).max() < 1e-9  # = the fit's own predictions
    assert np.linalg.norm(tips - data.tip_positions, axis=1).max() < 6 * synthetic.NOISE  # noise-level residual
    capsys.readouterr()


def test_bad_parameter_name_is_one_line_and_exit_2(tmp_path, capsys):
    data, _ = synthetic.noisy_fit()
    write_measured_tips(tmp_path / "tips.csv", data)
    assert main(["calibrate", "table5", str(tmp_path / "tips.csv"), "-o", str(tmp_path / "c.toml"), "--free", "kappa"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "free must name parameters" in err[0] and "'kappa'" in err[0]
