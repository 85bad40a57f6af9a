"""calibrate() on synthetic measurements of a perturbed Table 5 robot (tests/calibrate/synthetic.py):
the known truth is recovered within the reported standard deviations, a parameter the data cannot
determine is reported and held at its nominal value, bad input is a ValueError naming the field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ctr_casadi.calibrate import MeasuredTips, calibrate

from . import synthetic


def test_truth_recovered_within_three_reported_deviations():
    data, result = synthetic.noisy_fit()
    truth = synthetic.truth_theta()
    assert result.converged and not result.held and not result.excluded.any()
    assert set(result.free) == set(result.space.select(synthetic.FREE))
    for name in result.free:
        error = result.parameters[name] - truth[result.space.index(name)]
        assert abs(error) <= 3 * result.std[name], (name, error, result.std[name])
    # the residual's deviation estimates the noise put in (40 x 3 coordinates: within 20 %)
    assert abs(result.sigma / synthetic.NOISE - 1) < 0.2
    # the calibrated robot carries what was fitted
    calibration = result.robot.calibration
    assert calibration.alpha_offset == pytest.approx([result.parameters["alpha_offset_0"], result.parameters["alpha_offset_1"]])
    assert calibration.translation == pytest.approx([result.parameters[f"translation_{k}"] for k in range(3)])
    assert result.robot.tubes[0].precurvature == result.parameters["precurvature_0"]
    # errors drop from the nominal robot's to the noise level
    assert np.mean(result.tip_errors) < 3 * synthetic.NOISE < np.mean(result.nominal_tip_errors)


def test_unidentifiable_parameters_are_reported_and_held_at_nominal():
    data, _ = synthetic.noisy_fit()
    free = ("precurvature", "stiffness", "alpha_offset", "beta_offset_0", "poisson_ratio", "registration")
    result = calibrate(synthetic.robot(), data, free=free, settings=synthetic.SETTINGS)
    # without a load only the ratio of the two stiffnesses is seen; every alpha offset and a turn
    # of the registration about the insertion axis rotate the robot alike
    stiffness_held = [name for name in ("stiffness_0", "stiffness_1") if name in result.held]
    assert len(stiffness_held) == 1 and "rotation_2" in result.held
    assert "not determined" in result.held["rotation_2"]
    for name in result.held:
        assert name not in result.free and result.parameters[name] == result.nominal[name]
    # what the data do see is still recovered: the stiffness ratio
    ratio = result.parameters["stiffness_0"] / result.parameters["stiffness_1"]
    fitted = next(name for name in ("stiffness_0", "stiffness_1") if name in result.free)
    assert abs(ratio - synthetic.TRUTH_CHANGES["stiffness_0"]) <= 3 * result.std[fitted] * max(ratio, 1 / ratio) ** 2


def test_bad_input_names_the_field():
    data, _ = synthetic.noisy_fit()
    with pytest.raises(ValueError, match="free must name parameters"):
        calibrate(synthetic.robot(), data, free=("precurvature_7",), settings=synthetic.SETTINGS)
    with pytest.raises(ValueError, match="data.actuations must have 6 columns"):
        calibrate(__import__("ctr_casadi").presets.table2(), data, free=("precurvature",), settings=synthetic.SETTINGS)
    with pytest.raises(ValueError, match="settings must be a CalibrationSettings"):
        calibrate(synthetic.robot(), data, settings={"loss": "huber"})
    with pytest.raises(ValueError, match="tip_positions must have one row per actuation"):
        MeasuredTips(data.actuations, data.tip_positions[:-1])


def test_a_known_joint_lag_is_fitted_back_within_its_deviation():
    data, result, truth = synthetic.lag_fit()
    assert result.converged and not result.held and not result.excluded.any()
    space = result.space
    for name in result.free:
        error = result.parameters[name] - truth[space.index(name)]
        assert abs(error) <= 3 * result.std[name], (name, error, result.std[name])
    for name, lag in synthetic.TRUTH_LAGS.items():
        assert result.std[name] < 0.1 * lag  # determined, not just within a wide deviation
    # the lagged model fits to the noise; the same parameters without the lag miss by far more
    assert np.mean(result.tip_errors) < 3 * synthetic.NOISE
    theta = result.theta.copy()
    theta[[space.index(name) for name in synthetic.TRUTH_LAGS]] = 0.0
    without = dataclasses.replace(result, theta=theta).predict(data.actuations)  # signs from the row order
    assert np.mean(np.linalg.norm(without - data.tip_positions, axis=1)) > 10 * synthetic.NOISE


def test_a_lag_the_data_put_below_zero_is_held_at_zero():
    data, fitted, _ = synthetic.lag_fit()
    # the same tips with every motion sign flipped: the joints now LEAD their commands
    flipped = MeasuredTips(data.actuations, data.tip_positions,
                           motion_signs=-data.with_motion_signs(*synthetic.SETTINGS_DEAD_BANDS).motion_signs)
    result = calibrate(fitted.space.robot, flipped, free=("alpha_offset", "rotation_lag"), settings=synthetic.SETTINGS)
    for name in synthetic.TRUTH_LAGS:
        assert name in result.held and "< 0: the data show no lag" in result.held[name], result.held
        assert result.parameters[name] == 0.0


def test_the_calibrated_robot_file_predicts_what_the_result_predicts(tmp_path):
    """The lags travel in the Calibration block: a calibrated robot written to a file and read back
    predicts (predict_tips, what `ctr-casadi predict` runs) the result's own predictions, with the
    motion signs derived from the rows' order in both."""
    from ctr_casadi.calibrate import predict_tips
    from ctr_casadi.description.robot import Robot

    data, result, _ = synthetic.lag_fit()
    calibration = result.robot.calibration
    assert calibration.has_lag
    for name, lag in synthetic.TRUTH_LAGS.items():
        field, tube = name.rsplit("_", 1)
        assert getattr(calibration, field)[int(tube)] == result.parameters[name]
    result.robot.to_file(tmp_path / "calibrated.toml")
    robot = Robot.from_file(tmp_path / "calibrated.toml")
    assert robot == result.robot
    Q = data.actuations
    np.testing.assert_allclose(predict_tips(robot, Q, synthetic.SETTINGS), result.predict(Q), rtol=0, atol=1e-9)
    unlagged = dataclasses.replace(robot, calibration=dataclasses.replace(
        calibration, rotation_lag=(), translation_lag=()))
    assert np.abs(predict_tips(unlagged, Q, synthetic.SETTINGS) - result.predict(Q)).max() > 1e-4  # the lags matter


def test_a_lab_robot_file_is_calibrated_back_from_its_measurements():
    """Not the paper's robot: examples/robots/lab_2tube.toml, whose inner tube is in truth 5 % more
    curved and whose encoder of tube 0 reads 0.04 rad off; the converged tips of 24 model.solve
    calls at the truth (an independent path) with 0.1 mm noise: both fitted back within 3 of their
    deviations."""
    from pathlib import Path

    import ctr_casadi as cc

    nominal = cc.Robot.from_file(Path(__file__).resolve().parents[2] / "examples" / "robots" / "lab_2tube.toml")
    tubes = list(nominal.tubes)
    tubes[0] = dataclasses.replace(tubes[0], precurvature=1.05 * tubes[0].precurvature)
    truth = cc.Robot(tuple(tubes))
    rng = np.random.default_rng(3)
    Q = np.column_stack([rng.uniform(-np.pi, np.pi, (24, 2)), rng.uniform(0.10, 0.14, 24), rng.uniform(0.03, 0.06, 24)])
    offset = np.array([0.04, 0.0, 0.0, 0.0])
    model = synthetic.SETTINGS.build_model(truth)
    solutions = [model.solve(cc.Actuation.from_q(q + offset)) for q in Q]
    # only shapes the model certifies are measurements: 23 of the 24 here (a cold solve from zeros
    # lands on a refuted root, UNSTABLE; with fast_newton alone in the unloaded solve,
    # corrector_broyden_iterations=0, another's rotation ramp met a snap, BRANCH_CHANGED: 22)
    kept = np.array([s.converged for s in solutions])
    assert kept.sum() >= 20
    Q, tips = Q[kept], np.array([s.tip_position for s, k in zip(solutions, kept) if k])
    data = MeasuredTips(Q, tips + 1e-4 * rng.standard_normal(tips.shape))
    result = calibrate(nominal, data, free=("precurvature", "alpha_offset"), settings=synthetic.SETTINGS)
    for name, value in (("precurvature_0", truth.tubes[0].precurvature), ("alpha_offset_0", 0.04)):
        assert abs(result.parameters[name] - value) <= 3 * result.std[name], (name, result.parameters[name], value)
    assert result.error_statistics()["mean"] < 0.5  # mm: the noise, not the 5 % curvature
