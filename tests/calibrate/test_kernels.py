"""The exact tip derivatives of the row kernels (implicit function theorem on the graph) against a
central finite difference of re-solved rows (finite differences in this test only)."""

from __future__ import annotations

import numpy as np

from ctr_casadi.calibrate.kernels import build_kernels
from ctr_casadi.calibrate.parameters import ParameterSpace
from ctr_casadi.calibrate.rows import RowSolver

from . import synthetic


def test_exact_jacobian_matches_central_differences():
    robot = synthetic.robot()
    space = ParameterSpace(robot)
    model = synthetic.SETTINGS.build_model(robot)
    kernels = build_kernels(model, space, synthetic.SETTINGS.build_settings(), threads=1)
    Q = synthetic.actuations(3, seed=2)
    # motion signs of every kind, so the joint-lag columns are checked too
    signs = np.array([[1.0, -1.0, 1.0, 0.0], [-1.0, 1.0, -1.0, 1.0], [0.0, 1.0, 1.0, -1.0]])
    rows = RowSolver(model, space, kernels, Q, np.zeros((3, model.load_size)), tolerance=1e-13, max_steps=30,
                     signs=signs)
    theta = synthetic.truth_theta()
    for name, value in (("rotation_lag_0", 0.04), ("rotation_lag_1", 0.02), ("translation_lag_0", 5e-4)):
        theta[space.index(name)] = value
    shapes = rows.solve(theta, np.zeros((3, model.n_unknowns)))
    assert shapes.ok.all()
    tips, directions, d_tip, d_direction = rows.jacobians(theta, shapes.unknowns)
    assert np.abs(tips - shapes.tips).max() < 1e-15 + 1e-12
    scales = space.scales()
    for k in range(space.size):
        h = 1e-6 * scales[k]
        step = np.zeros(space.size)
        step[k] = h
        plus, minus = rows.solve(theta + step, shapes.unknowns), rows.solve(theta - step, shapes.unknowns)
        for exact, high, low in ((d_tip, plus.tips, minus.tips), (d_direction, plus.directions, minus.directions)):
            difference = (high - low) / (2 * h)
            # O(h^2) truncation and 1e-13 / h round-off, relative to the column's size
            size = max(np.abs(exact[:, :, k]).max(), 1e-3)
            assert np.abs(exact[:, :, k] - difference).max() <= 1e-5 * size, space.names[k]
    # a lag enters as q + offset - lag s: its column is exactly -s times the offset's column
    for lag, offset, j in (("rotation_lag", "alpha_offset", 0), ("translation_lag", "beta_offset", 2)):
        for i in range(2):
            lag_column, offset_column = d_tip[:, :, space.index(f"{lag}_{i}")], d_tip[:, :, space.index(f"{offset}_{i}")]
            assert np.array_equal(lag_column, -signs[:, [j + i]] * offset_column)
