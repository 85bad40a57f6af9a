"""``calibrate``: fit a robot's physical parameters to measured tips.

0. Rows without ``motion_signs`` get them from their order (``data.motion_signs``, the settings'
   dead bands): what a joint lag (``rotation_lag``, ``translation_lag``) multiplies.
1. The rows are solved at the nominal parameters; a row without a valid shape there (its model
   actuation breaks the actuation rules, or no root) is excluded and counted.
2. The free parameters the data cannot see or tell apart at the nominal point are held
   (``identifiability.degenerate``).
3. ``scipy.optimize.least_squares`` (trust-region reflective, with bounds, optional robust loss)
   on the scaled free parameters with the exact Jacobian (``problem``, ``kernels``).
4. Standard deviations and correlations at the fit; parameters over the limits, and joint lags
   fitted below 0 (no lag: the joint would lead its command), are held at their nominal values
   (0 for a lag) and the rest fitted again (``CalibrationSettings.max_refits`` rounds).
"""

from __future__ import annotations

import time

import numpy as np

from ..description.loads import Loads
from ..description.robot import Robot
from . import identifiability
from .data import MeasuredTips
from .kernels import build_kernels
from .parameters import ParameterSpace
from .problem import Problem
from .result import CalibrationResult
from .rows import RowSolver
from .settings import CalibrationSettings


def _check(robot, data, loads, settings):
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a ctr_casadi.Robot, got {type(robot).__name__}")
    if not isinstance(data, MeasuredTips):
        raise ValueError(f"data must be a ctr_casadi.calibrate.MeasuredTips, got {type(data).__name__}")
    if data.n_tubes != robot.n_tubes:
        raise ValueError(f"data.actuations must have {2 * robot.n_tubes} columns for a {robot.n_tubes}-tube robot, "
                         f"got {2 * data.n_tubes}")
    if loads is not None and not isinstance(loads, Loads):
        raise ValueError(f"loads must be a ctr_casadi.Loads or None, got {type(loads).__name__}")
    if not isinstance(settings, CalibrationSettings):
        raise ValueError(f"settings must be a CalibrationSettings, got {type(settings).__name__}")


def _fit(problem: Problem, space: ParameterSpace, settings: CalibrationSettings):
    from scipy.optimize import least_squares  # here: importing ctr_casadi stays free of scipy's import time

    low, high = space.bounds()
    lower = (low[problem.free] - problem.theta_fixed[problem.free]) / problem.scales
    upper = (high[problem.free] - problem.theta_fixed[problem.free]) / problem.scales
    return least_squares(problem.residual, np.zeros(len(problem.free)), jac=problem.jacobian, bounds=(lower, upper),
                         method="trf", loss=settings.loss, f_scale=settings.loss_scale,
                         max_nfev=settings.max_evaluations, xtol=settings.step_tolerance,
                         ftol=settings.step_tolerance, gtol=1e-12)


def _statistics(problem: Problem, x, names):
    J, r = problem.jacobian(x), problem.residual(x)
    cov, sigma2 = identifiability.covariance(J, r)
    std_relative = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return std_relative, identifiability.correlations(cov), sigma2


def _rounds(rows, data, space, free, settings):
    """Fit, assess, hold, refit (module docstring); returns the last fit's numbers."""
    theta, scales, held, evaluations = space.nominal(), space.scales(), {}, 0
    nominal = space.nominal()
    for round_ in range(settings.max_refits + 1):
        problem = Problem(rows, data, theta, [space.index(n) for n in free], scales, settings.direction_weight)
        if round_ == 0:
            blind = identifiability.degenerate(problem.jacobian(np.zeros(len(free))), free, settings.min_singular_ratio)
            held.update(blind)
            free = [n for n in free if n not in blind]
            if not free:
                raise ValueError(f"free: no parameter is determined by the data ({'; '.join(f'{k}: {v}' for k, v in held.items())})")
            problem = Problem(rows, data, theta, [space.index(n) for n in free], scales, settings.direction_weight)
        fit = _fit(problem, space, settings)
        evaluations += problem.evaluations
        theta = problem.theta(fit.x)
        std_relative, corr, sigma2 = _statistics(problem, fit.x, free)
        worse = identifiability.poorly_determined(std_relative, corr, free, settings.max_relative_std,
                                                  settings.max_correlation)
        worse.update(_negative_lags(space, theta, free))
        if not worse or round_ == settings.max_refits or len(worse) == len(free):
            break
        held.update(worse)
        for name in worse:
            theta[space.index(name)] = nominal[space.index(name)]
        free = [n for n in free if n not in worse]
    std = {name: float(s * scales[space.index(name)]) for name, s in zip(free, std_relative)}
    return theta, free, held, std, corr, sigma2, fit, evaluations, problem


def _negative_lags(space: ParameterSpace, theta, free) -> dict:
    """{name: reason} of the fitted joint lags below 0: the lags are fitted without a bound (a start
    ON the bound 0 stalls trust-region reflective when the cost pulls across it) and one the data
    put below 0 is no lag (the joint leads its command): held at 0 and the rest refitted. Like the
    other holds, not when the refit rounds are used up or nothing else would stay free: then the
    negative value is what the result reports."""
    return {name: f"fitted {theta[space.index(name)]:.3g} < 0: the data show no lag of this joint (held at 0)"
            for name in free if name in space.lag_names and theta[space.index(name)] < 0}


DEFAULT_FREE = ("precurvature", "alpha_offset", "registration")


def calibrate(robot: Robot, data: MeasuredTips, free=DEFAULT_FREE,
              loads: Loads | None = None, settings: CalibrationSettings | None = None) -> CalibrationResult:
    """Fit the ``free`` parameters (names or groups, ``parameters`` module) of ``robot`` to ``data``
    (commanded actuations and measured tips) under ``loads`` (one ``Loads`` for every row, base
    frame; default none). Module docstring for the steps."""
    settings = CalibrationSettings() if settings is None else settings
    _check(robot, data, loads, settings)
    start = time.perf_counter()
    data = data.with_motion_signs(settings.rotation_dead_band, settings.translation_dead_band)
    space = ParameterSpace(robot)
    free = list(space.select(free))
    if not free:
        raise ValueError("free must name at least one parameter")
    model = settings.build_model(robot, 0 if loads is None else len(loads.point_forces))
    kernels = build_kernels(model, space, settings.build_settings(), settings.threads, settings.derivative_directions)
    w = model.load_layout.encode(Loads() if loads is None else loads)
    W = np.tile(w, (len(data), 1))
    all_rows = RowSolver(model, space, kernels, data.actuations, W, settings.tolerance, settings.max_newton_steps,
                         data.motion_signs)
    at_nominal = all_rows.solve(space.nominal(), np.zeros((len(data), model.n_unknowns)))
    used = at_nominal.ok
    if not used.any():
        raise ValueError("data: no row has a valid shape at the nominal parameters (check the actuation convention)")
    rows = RowSolver(model, space, kernels, data.actuations[used], W[used], settings.tolerance, settings.max_newton_steps,
                     data.motion_signs[used])
    theta, free, held, std, corr, sigma2, fit, evaluations, problem = _rounds(rows, data.rows(used), space, free, settings)
    tips = np.full((len(data), 3), np.nan)
    tips[used] = problem.shapes(fit.x).tips
    residuals = tips - data.tip_positions
    names = space.names
    label = (f"{settings.model} order {settings.order}, {settings.resolution} pieces per section" if settings.model == "pcs"
             else f"cosserat, {settings.resolution} RK4 steps per segment")
    notes = (f"calibrated ({label}) on {int(used.sum())} measured tips; free: {', '.join(free)}; "
             f"mean tip error {np.nanmean(np.linalg.norm(residuals, axis=1)) * 1e3:.3f} mm")
    return CalibrationResult(
        robot=space.robot_at(theta, notes, (settings.rotation_dead_band, settings.translation_dead_band)), parameters=dict(zip(names, theta)), nominal=dict(zip(names, space.nominal())),
        free=tuple(free), held=held, std=std, correlation=corr, sigma=float(np.sqrt(sigma2)), residuals=residuals,
        tip_errors=np.linalg.norm(residuals, axis=1),
        nominal_tip_errors=np.linalg.norm(at_nominal.tips - data.tip_positions, axis=1),
        excluded=~used, converged=bool(fit.status > 0), message=str(fit.message), evaluations=evaluations,
        time_s=time.perf_counter() - start, model=label, theta=theta, space=space, kernels=kernels, shape_model=model,
        tolerance=settings.tolerance, max_steps=settings.max_newton_steps,
        dead_bands=(settings.rotation_dead_band, settings.translation_dead_band))
