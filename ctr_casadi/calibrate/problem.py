"""The least-squares problem of a calibration: residual vector and its exact Jacobian.

The unknowns are the free parameters, scaled: theta = theta_fixed + scale * x on the free entries
(``ParameterSpace.scales``). Per row, the residual is the predicted minus the measured tip
position [m] (measurement frame), then, with a ``direction_weight`` > 0 and measured directions,
the predicted minus the measured tip tangent times that weight [m/rad]. The Jacobian is the rows'
exact d tip / d theta (``kernels``) times the scales. Each evaluation starts every row from the
roots of the last evaluation that solved all rows (warm starts).
"""

from __future__ import annotations

import numpy as np

from .data import MeasuredTips
from .rows import RowShapes, RowSolver


class Problem:
    """residual(x) and jacobian(x) of one fit (module docstring)."""

    def __init__(self, rows: RowSolver, data: MeasuredTips, theta_fixed: np.ndarray, free: list[int],
                 scales: np.ndarray, direction_weight: float):
        self.rows, self.data = rows, data
        self.theta_fixed = np.asarray(theta_fixed, dtype=float)
        self.free = list(free)
        self.scales = np.asarray(scales, dtype=float)[self.free]
        self.weight = float(direction_weight) if data.tip_directions is not None else 0.0
        self.guesses = np.zeros((len(data), rows.model.n_unknowns))
        self._last: tuple[bytes, RowShapes] | None = None
        self.evaluations = 0

    def theta(self, x) -> np.ndarray:
        theta = self.theta_fixed.copy()
        theta[self.free] += self.scales * np.asarray(x, dtype=float)
        return theta

    def shapes(self, x) -> RowShapes:
        key = np.asarray(x, dtype=float).tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        shapes = self.rows.solve(self.theta(x), self.guesses)
        self.evaluations += 1
        if shapes.ok.all():
            self.guesses = shapes.unknowns
        self._last = (key, shapes)
        return shapes

    def stack(self, tips, directions) -> np.ndarray:
        parts = [(tips - self.data.tip_positions)]
        if self.weight:
            parts.append(self.weight * (directions - self.data.tip_directions))
        return np.hstack(parts).ravel()

    def residual(self, x) -> np.ndarray:
        shapes = self.shapes(x)
        return self.stack(shapes.tips, shapes.directions)

    def jacobian(self, x) -> np.ndarray:
        shapes = self.shapes(x)
        if not shapes.ok.all():
            raise RuntimeError("the Jacobian was asked at parameters where some rows have no shape")
        _, _, d_tip, d_direction = self.rows.jacobians(self.theta(x), shapes.unknowns)
        blocks = [d_tip[:, :, self.free]]
        if self.weight:
            blocks.append(self.weight * d_direction[:, :, self.free])
        J = np.concatenate(blocks, axis=1)  # (K, 3 or 6, p), rows in the order of ``stack``
        return J.reshape(-1, len(self.free)) * self.scales
