"""What a calibration returns: the calibrated robot, the parameters with their uncertainty, the
residuals, and predictions in the measurement frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..description.robot import Robot
from .data import MeasuredTips
from .data import motion_signs as data_motion_signs
from .kernels import RowKernels, build_kernels
from .parameters import ParameterSpace
from .rows import RowSolver
from .settings import CalibrationSettings


@dataclass
class CalibrationResult:
    """The outcome of ``calibrate`` (SI units; parameter names: ``parameters`` module)."""

    robot: Robot
    """The calibrated robot: fitted tubes and a ``Calibration`` block (joint offsets, R, t, and
    the joint lags ``rotation_lag_<i>``, ``translation_lag_<i>`` with their dead bands), so that
    its robot file predicts what ``predict`` does (``predict_tips``)."""
    parameters: dict
    """Every parameter's value, name -> value (held and not-free ones at their nominal values)."""
    nominal: dict
    """Every parameter's nominal value."""
    free: tuple
    """The parameters fitted (free and determined by the data)."""
    held: dict
    """Parameters asked to be free but held at nominal: name -> why the data do not determine them."""
    std: dict
    """Standard deviation of each fitted parameter, sigma^2 (J^T J)^-1 (Gauss-Newton)."""
    correlation: np.ndarray
    """(p, p) correlations of the fitted parameters, in the order of ``free``."""
    sigma: float
    """sqrt(|r|^2 / (m - p)): the residual's standard deviation per coordinate [m]."""
    residuals: np.ndarray
    """(K, 3) predicted minus measured tip [m], measurement frame (NaN on excluded rows)."""
    tip_errors: np.ndarray
    """(K,) |predicted - measured| [m] (NaN on excluded rows)."""
    nominal_tip_errors: np.ndarray
    """(K,) the same at the nominal parameters."""
    excluded: np.ndarray
    """(K,) bool: rows without a valid shape at the nominal parameters (not fitted)."""
    converged: bool
    """least_squares ended on a tolerance (not the evaluation limit)."""
    message: str
    """least_squares' last message."""
    evaluations: int
    """Evaluations of all rows (every fit round)."""
    time_s: float
    """Wall time of the whole calibration [s] (kernel build included)."""
    model: str
    """The model fitted, e.g. "pcs order 4, 1 pieces per section"."""
    theta: np.ndarray = field(repr=False, default=None)
    space: ParameterSpace = field(repr=False, default=None)
    kernels: RowKernels = field(repr=False, default=None)
    shape_model: object = field(repr=False, default=None)
    tolerance: float = 1e-10
    max_steps: int = 15
    dead_bands: tuple = (1e-3, 1e-5)
    """(rotation [rad], translation [m]) dead bands of the motion signs ``predict`` derives."""

    def predict(self, actuations, loads=None, motion_signs=None) -> np.ndarray:
        """(K, 3) tip positions [m] in the measurement frame for (K, 2n) COMMANDED actuations
        (offsets added, lags times ``motion_signs`` subtracted), NaN where a row has no shape;
        ``loads``: None or one load vector; ``motion_signs``: (K, 2n) -1/0/+1 (``data``), None:
        derived from the rows' order with ``dead_bands`` (no history before the first row)."""
        Q = np.atleast_2d(np.asarray(actuations, dtype=float))
        n = self.space.n_tubes
        if Q.ndim != 2 or Q.shape[1] != 2 * n or not np.isfinite(Q).all():
            raise ValueError(f"actuations must be a finite (K, {2 * n}) array [alpha | beta], got shape {Q.shape}")
        if motion_signs is None:
            signs = data_motion_signs(Q, *self.dead_bands)
        else:
            signs = MeasuredTips(Q, np.zeros((len(Q), 3)), motion_signs=motion_signs).motion_signs
        w = self.shape_model.unloaded_load_vector(None) if loads is None else np.asarray(loads, dtype=float)
        rows = RowSolver(self.shape_model, self.space, self.kernels, Q, np.tile(w, (len(Q), 1)),
                         self.tolerance, self.max_steps, signs)
        return rows.solve(self.theta, np.zeros((len(Q), self.shape_model.n_unknowns))).tips

    def error_statistics(self, errors=None) -> dict:
        """{mean, median, p95, max} of tip errors [mm] (default: ``tip_errors``, rows fitted)."""
        e = np.asarray(self.tip_errors if errors is None else errors, dtype=float)
        e = e[np.isfinite(e)] * 1e3
        return {"mean": float(e.mean()), "median": float(np.median(e)), "p95": float(np.percentile(e, 95)),
                "max": float(e.max())}

    def summary(self) -> dict:
        """Plain numbers (JSON): parameters, deviations, held ones, errors before and after."""
        return {"model": self.model, "free": list(self.free), "held": dict(self.held),
                "parameters": {k: float(v) for k, v in self.parameters.items()},
                "nominal": {k: float(v) for k, v in self.nominal.items()},
                "std": {k: float(v) for k, v in self.std.items()}, "sigma_m": self.sigma,
                "tip_error_mm": self.error_statistics(),
                "nominal_tip_error_mm": self.error_statistics(self.nominal_tip_errors),
                "excluded_rows": int(self.excluded.sum()), "converged": self.converged, "message": self.message,
                "evaluations": self.evaluations, "time_s": self.time_s}


def predict_tips(robot: Robot, actuations, settings=None, motion_signs=None) -> np.ndarray:
    """(K, 3) tips [m] in the measurement frame of a (calibrated) ``robot`` for (K, 2n) COMMANDED
    actuations: its ``calibration`` offsets added, its joint lags times the motion signs
    subtracted (``motion_signs`` (K, 2n), or None: derived from the rows' order with the
    calibration's dead bands, no history before the first row), its registration applied
    (identity without one), no load; NaN where a row has no valid shape. ``settings``: a
    ``CalibrationSettings`` (the model; default PCS order 4, 1 piece per section)."""
    settings = CalibrationSettings() if settings is None else settings
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a ctr_casadi.Robot, got {type(robot).__name__}")
    Q = np.atleast_2d(np.asarray(actuations, dtype=float))
    if Q.ndim != 2 or Q.shape[1] != 2 * robot.n_tubes or not np.isfinite(Q).all():
        raise ValueError(f"actuations must be a finite (K, {2 * robot.n_tubes}) array [alpha | beta], got shape {Q.shape}")
    space, model = ParameterSpace(robot), settings.build_model(robot)
    kernels = build_kernels(model, space, settings.build_settings(), settings.threads, settings.derivative_directions)
    calibration = robot.calibration
    if motion_signs is not None:
        signs = MeasuredTips(Q, np.zeros((len(Q), 3)), motion_signs=motion_signs).motion_signs
    elif calibration is not None and calibration.has_lag:
        signs = data_motion_signs(Q, calibration.rotation_dead_band, calibration.translation_dead_band)
    else:
        signs = np.zeros_like(Q)
    rows = RowSolver(model, space, kernels, Q, np.tile(model.unloaded_load_vector(None), (len(Q), 1)),
                     settings.tolerance, settings.max_newton_steps, signs)
    return rows.solve(space.nominal(), np.zeros((len(Q), model.n_unknowns))).tips
