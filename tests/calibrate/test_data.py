"""MeasuredTips and its CSV."""

from __future__ import annotations

import numpy as np
import pytest

from ctr_casadi.calibrate import MeasuredTips, read_measured_tips, write_measured_tips
from ctr_casadi.calibrate.data import motion_signs


def test_csv_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    directions = rng.standard_normal((5, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    data = MeasuredTips(rng.uniform(0, 0.1, (5, 6)), rng.uniform(-0.1, 0.1, (5, 3)), directions,
                        rng.integers(-1, 2, (5, 6)))
    write_measured_tips(tmp_path / "tips.csv", data)
    back = read_measured_tips(tmp_path / "tips.csv")
    assert back.n_tubes == 3
    for field in ("actuations", "tip_positions", "tip_directions", "motion_signs"):
        assert np.array_equal(getattr(back, field), getattr(data, field))
    assert np.array_equal(back.rows(slice(2, 4)).motion_signs, data.motion_signs[2:4])


def test_motion_signs_follow_the_commanded_history_with_a_dead_band():
    # one rotation (column 0) and one translation (column 1), dead bands 0.01 rad and 1 mm
    alpha = [0.0, 0.005, 0.02, 0.05, 0.045, 0.041, 0.03, 0.035, 0.036, 3.13, -3.13, -3.12, 3.135]
    beta = [0.010, 0.0105, 0.012, 0.012, 0.0115, 0.0109, 0.0111, 0.013, 0.013, 0.013, 0.013, 0.0125, 0.0125]
    signs = motion_signs(np.column_stack([alpha, beta]), 0.01, 1e-3)
    # 0 until the first motion beyond the band; a turn back within the band keeps the sign; the
    # jump 3.13 -> -3.13 is a +0.023 rad motion written modulo 2 pi, -3.12 -> 3.135 is -0.028 rad
    assert signs[:, 0].tolist() == [0, 0, 1, 1, 1, 1, -1, -1, -1, 1, 1, 1, -1]
    assert signs[:, 1].tolist() == [0, 0, 1, 1, 1, -1, -1, 1, 1, 1, 1, 1, 1]
    data = MeasuredTips(np.column_stack([alpha, beta]), np.zeros((13, 3)))
    assert np.array_equal(data.with_motion_signs(0.01, 1e-3).motion_signs, signs)


def test_bad_measurements_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="tip_positions must be finite, row 1"):
        MeasuredTips(np.zeros((2, 4)), [[0, 0, 0.1], [np.nan, 0, 0.1]])
    with pytest.raises(ValueError, match="actuations must have 2n columns"):
        MeasuredTips(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="tip_directions must be unit vectors"):
        MeasuredTips(np.zeros((1, 4)), np.zeros((1, 3)), [[0, 0, 2.0]])
    with pytest.raises(ValueError, match="motion_signs must be -1, 0 or \\+1"):
        MeasuredTips(np.zeros((1, 2)), np.zeros((1, 3)), motion_signs=[[0.5, 0]])
    with pytest.raises(ValueError, match="rotation_dead_band must be a finite number >= 0"):
        motion_signs(np.zeros((2, 2)), -1.0)
    (tmp_path / "bad.csv").write_text("alpha_0_rad,beta_0_m,tip_x_m\n0,0.1,0\n")
    with pytest.raises(ValueError, match="missing columns tip_y_m, tip_z_m"):
        read_measured_tips(tmp_path / "bad.csv")
