"""Tip-error statistics, the residual's diagnostics, and the model check against Cosserat."""

from __future__ import annotations

import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen import backend


def statistics_mm(errors_m, lengths_m=None) -> dict:
    """{mean, median, p95, max} [mm] of tip errors [m] (finite ones), and the same in % of the
    robot's length (``lengths_m``: each row's exposed length) when given."""
    e = np.asarray(errors_m, dtype=float)
    keep = np.isfinite(e)
    stats = {"mean": float(e[keep].mean() * 1e3), "median": float(np.median(e[keep]) * 1e3),
             "p95": float(np.percentile(e[keep], 95) * 1e3), "max": float(e[keep].max() * 1e3),
             "rows": int(keep.sum())}
    if lengths_m is not None:
        relative = e[keep] / np.asarray(lengths_m)[keep] * 100
        stats.update(mean_percent=float(relative.mean()), max_percent=float(relative.max()))
    return stats


def exposed_lengths(robot: cc.Robot, actuations) -> np.ndarray:
    """The innermost tube's exposed length l_1 = L_1 - beta_1 [m] of each commanded row."""
    return robot.tubes[0].length - np.asarray(actuations)[:, robot.n_tubes]


def residual_diagnostics(signs, actuations, residuals_m) -> dict:
    """What the residual looks like: its growth with the relative rotation of the two tubes that
    rotate (ours 0 and 1), its mean y difference between the rows where tube 1 last rotated one way
    or the other (``signs``: the rows' motion signs, ``MeasuredTips.motion_signs``; friction:
    hysteresis), and the size of a row-to-row change at small motion."""
    Q, r, S = np.asarray(actuations), np.asarray(residuals_m), np.asarray(signs)
    keep = np.isfinite(r).all(axis=1)
    Q, r, S = Q[keep], r[keep], S[keep]
    error = np.linalg.norm(r, axis=1)
    relative = np.abs(np.angle(np.exp(1j * (Q[:, 0] - Q[:, 1]))))
    bins = np.linspace(0, np.pi, 5)
    by_rotation = {f"{np.degrees(lo):.0f}-{np.degrees(hi):.0f} deg": float(error[(relative >= lo) & (relative < hi)].mean() * 1e3)
                   for lo, hi in zip(bins[:-1], bins[1:]) if np.any((relative >= lo) & (relative < hi))}
    sign = S[:, 1]
    up, down = r[sign > 0], r[sign < 0]
    steps = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    small = steps < np.percentile(steps, 10)
    return {"mean_error_mm_by_relative_rotation": by_rotation,
            "mean_residual_y_mm_tube1_rotating_up": float(up[:, 1].mean() * 1e3) if len(up) else None,
            "mean_residual_y_mm_tube1_rotating_down": float(down[:, 1].mean() * 1e3) if len(down) else None,
            "correlation_error_vs_relative_rotation": float(np.corrcoef(relative, error)[0, 1]),
            "median_residual_change_mm_small_motion": float(np.median(np.linalg.norm(np.diff(r, axis=0), axis=1)[small]) * 1e3)}


def cosserat_gap(result, actuations, signs, rows, steps_per_segment: int = 40) -> dict:
    """The fitted model's tips against Cosserat (``steps_per_segment`` RK4 steps) at the
    calibrated robot on ``rows`` of the commanded actuations and their motion ``signs`` [mm]: the
    model error inside the fit (both see commanded + offsets - lags x signs)."""
    robot = result.robot
    model = cc.CosseratModel(robot, steps_per_segment=steps_per_segment, point_force_slots=0)
    predicted = result.predict(actuations[rows], motion_signs=signs[rows])
    model_actuations = actuations[rows] + result.space.actuation_offset(result.theta, signs[rows])
    gaps = []
    with backend.using("vm"):
        for q, tip in zip(model_actuations, predicted):
            solution = model.solve(cc.Actuation.from_q(q))
            gaps.append(np.linalg.norm(robot.calibration.to_measurement_frame(solution.tip_position) - tip)
                        if solution.converged else np.nan)
    gaps = np.array(gaps) * 1e3
    return {"rows": len(gaps), "converged": int(np.isfinite(gaps).sum()), "mean_mm": float(np.nanmean(gaps)),
            "max_mm": float(np.nanmax(gaps)), "steps_per_segment": steps_per_segment}
