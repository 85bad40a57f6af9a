"""Synthetic measurements for the calibration tests: a known perturbation of the Table 5 robot's
parameters, known joint offsets and registration, tips from ``model.solve`` at the perturbed robot
(an independent path: the model's own solve, ``Calibration.model_actuation`` and
``Calibration.to_measurement_frame``, not the calibration's kernels), plus Gaussian noise.

The data and the fits are built once per session (``functools.cache``): several test modules
check the same fit."""

from __future__ import annotations

import functools

import numpy as np

import ctr_casadi as cc
from ctr_casadi.calibrate import CalibrationSettings, MeasuredTips, ParameterSpace, calibrate
from ctr_casadi.codegen import backend

#: The kernels run in CasADi's VM in the suite (no 10-25 s compile on a cold build cache).
SETTINGS = CalibrationSettings(backend="vm")
ROWS = 40
#: Tracker-like noise on every coordinate [m].
NOISE = 1e-4
TRUTH_CHANGES = {"precurvature_0": 1.06, "precurvature_1": 0.95, "stiffness_0": 1.2}
TRUTH_VALUES = {"alpha_offset_0": 0.05, "alpha_offset_1": -0.03, "beta_offset_0": 0.002, "poisson_ratio": 0.4,
                "rotation_0": 0.02, "rotation_1": -0.015, "translation_0": 0.003, "translation_1": -0.002,
                "translation_2": 0.001}
FREE = ("precurvature", "stiffness_0", "alpha_offset", "beta_offset_0", "poisson_ratio", "rotation_0", "rotation_1",
        "translation")


def robot() -> cc.Robot:
    return cc.presets.table5()


def truth_theta() -> np.ndarray:
    space = ParameterSpace(robot())
    theta = space.nominal()
    for name, factor in TRUTH_CHANGES.items():
        theta[space.index(name)] *= factor
    for name, value in TRUTH_VALUES.items():
        theta[space.index(name)] = value
    return theta


def actuations(rows: int, seed: int) -> np.ndarray:
    """Commanded actuations whose model actuations (offsets added) are valid for the robot."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-np.pi, np.pi, (rows, 2)), rng.uniform(0.05, 0.09, rows),
                            rng.uniform(0.0, 0.03, rows)])


def measured(Q: np.ndarray, noise: float, seed: int) -> MeasuredTips:
    """Tips of the truth robot at the commanded ``Q`` by model.solve, in the measurement frame."""
    truth = ParameterSpace(robot()).robot_at(truth_theta())
    model = SETTINGS.build_model(truth)
    tips = []
    with backend.using("vm"):
        for q in Q:
            solution = model.solve(cc.Actuation.from_q(truth.calibration.model_actuation(q)), robot=truth)
            assert solution.converged
            tips.append(truth.calibration.to_measurement_frame(solution.tip_position))
    rng = np.random.default_rng(seed + 1)
    return MeasuredTips(Q, np.array(tips) + noise * rng.standard_normal((len(Q), 3)))


@functools.cache
def noisy_fit():
    """(data, result) of the fit of FREE to ROWS noisy measurements."""
    data = measured(actuations(ROWS, 0), NOISE, 0)
    return data, calibrate(robot(), data, free=FREE, settings=SETTINGS)


#: The joint lags of ``lag_fit``'s truth [rad] and its trajectory's length.
TRUTH_LAGS = {"rotation_lag_0": 0.06, "rotation_lag_1": 0.035}
LAG_ROWS = 36
LAG_FREE = ("precurvature", "alpha_offset", "rotation_lag")
SETTINGS_DEAD_BANDS = (SETTINGS.rotation_dead_band, SETTINGS.translation_dead_band)


def trajectory(rows: int) -> np.ndarray:
    """A commanded trajectory whose two rotations turn back several times (and wrap past pi)."""
    k = np.arange(rows)
    alpha = np.column_stack([2.5 * np.sin(2 * np.pi * k / 13), 3.0 * np.sin(2 * np.pi * k / 9 + 0.7) + 0.4])
    alpha = (alpha + np.pi) % (2 * np.pi) - np.pi
    return np.column_stack([alpha, 0.07 + 0.015 * np.sin(2 * np.pi * k / 17), np.full(rows, 0.015)])


@functools.cache
def lag_fit():
    """(data, result, truth theta) of the fit of LAG_FREE to a trajectory measured on the truth
    robot whose rotations lag by TRUTH_LAGS: the model actuation is the robot's
    ``Calibration.model_actuation(q)`` minus lag x the last motion's sign (the data carry no signs:
    ``calibrate`` derives them from the row order)."""
    space = ParameterSpace(robot())
    theta = truth_theta()
    for name, value in TRUTH_LAGS.items():
        theta[space.index(name)] = value
    truth = space.robot_at(theta)
    Q = trajectory(LAG_ROWS)
    n = truth.n_tubes
    alpha = np.unwrap(Q[:, :n], axis=0)
    signs = np.vstack([np.zeros((1, n)), np.sign(np.diff(alpha, axis=0))])  # every step here is a clear motion
    lags = np.array([TRUTH_LAGS[f"rotation_lag_{i}"] for i in range(n)])
    model = SETTINGS.build_model(truth)
    tips = []
    with backend.using("vm"):
        for q, s in zip(Q, signs):
            q_model = truth.calibration.model_actuation(q) - np.concatenate([lags * s, np.zeros(n)])
            solution = model.solve(cc.Actuation.from_q(q_model), robot=truth)
            assert solution.converged
            tips.append(truth.calibration.to_measurement_frame(solution.tip_position))
    rng = np.random.default_rng(5)
    data = MeasuredTips(Q, np.array(tips) + NOISE * rng.standard_normal((len(Q), 3)))
    # the truth robot's other parameters are the fit's nominal ones, so only LAG_FREE differ
    nominal = ParameterSpace(robot()).nominal()
    nominal_robot = ParameterSpace(robot()).robot_at(np.where(np.isin(space.names, space.select(LAG_FREE)), nominal, theta))
    return data, calibrate(nominal_robot, data, free=LAG_FREE, settings=SETTINGS), theta
