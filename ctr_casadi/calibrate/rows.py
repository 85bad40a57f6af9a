"""Every row's shape at a parameter vector: warm-started Newton on all rows at once.

The mapped ``step`` kernel (``kernels``) runs on every row until each row's max-abs residual is
within the tolerance, starting from the rows' unknowns of the previous evaluation (warm starts:
between two iterations of the fit the parameters move a little, so two or three steps do). A row
that does not converge that way is solved on its own by ``model.solve`` (the solve policy with
its load and rotation ramps, in CasADi's VM) at the robot of those parameters; if that fails too, the
evaluation reports the row as failed and the caller treats the parameters as out of reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..codegen import backend
from ..description.robot import Actuation, Robot, invalid_actuations
from ..models.base import ShapeModel
from .kernels import RowKernels
from .parameters import ParameterSpace


@dataclass
class RowShapes:
    """The rows' roots and measurement-frame tips at one parameter vector."""

    unknowns: np.ndarray
    """(K, n_z) the roots (the next evaluation's warm start)."""
    tips: np.ndarray
    """(K, 3) tip positions in the measurement frame [m] (NaN where a row failed)."""
    directions: np.ndarray
    """(K, 3) unit tip tangents in the measurement frame (NaN where a row failed)."""
    ok: np.ndarray
    """(K,) bool: the row converged and its model actuation is valid."""
    newton_steps: int
    """Mapped Newton steps taken."""
    rescued: int
    """Rows solved one by one by ``model.solve`` after the mapped steps missed."""


class RowSolver:
    """Solves all rows of a data set for any parameter vector (module docstring)."""

    def __init__(self, model: ShapeModel, space: ParameterSpace, kernels: RowKernels, actuations: np.ndarray,
                 loads: np.ndarray, tolerance: float, max_steps: int, signs: np.ndarray | None = None):
        """``signs``: the rows' (K, 2n) motion signs (``data.motion_signs``), None: zeros (no lag)."""
        self.model, self.space, self.kernels = model, space, kernels
        self.Q = np.ascontiguousarray(actuations, dtype=float)
        self.S = np.zeros_like(self.Q) if signs is None else np.ascontiguousarray(signs, dtype=float)
        if self.S.shape != self.Q.shape:
            raise ValueError(f"signs must have the actuations' shape {self.Q.shape}, got {self.S.shape}")
        self.W = np.ascontiguousarray(loads, dtype=float)
        self.p0 = space.robot.design_vector()
        self.R0 = space.nominal_rotation().ravel(order="F")
        self.tolerance, self.max_steps = tolerance, max_steps

    def __len__(self) -> int:
        return len(self.Q)

    def robot_at(self, theta) -> Robot | None:
        """The robot at theta, or None if theta makes an invalid tube (ValueError of ``Tube``)."""
        try:
            return self.space.robot_at(theta)
        except ValueError:
            return None

    def valid_rows(self, theta, robot: Robot) -> np.ndarray:
        return ~invalid_actuations(self.model_actuations(theta), robot)

    def model_actuations(self, theta) -> np.ndarray:
        """(K, 2n) what the model sees: commanded + offsets - lags x motion signs."""
        return self.Q + self.space.actuation_offset(np.asarray(theta, dtype=float), self.S)

    def _step(self, Z, theta):
        K = len(Z)
        f = self.kernels.mapped("step", K)
        out = f(Z.T, self.Q.T, self.S.T, self.W.T, self.p0, self.R0, theta)
        z_next, worst, tip, direction = (np.asarray(v) for v in out)
        return z_next.T, worst.ravel(), tip.T, direction.T

    def solve(self, theta, guesses: np.ndarray) -> RowShapes:
        """The rows at ``theta`` from ``guesses`` (K, n_z)."""
        theta = np.asarray(theta, dtype=float)
        K = len(self)
        robot = self.robot_at(theta)
        nan = np.full((K, 3), np.nan)
        if robot is None:
            return RowShapes(np.array(guesses, dtype=float), nan, nan.copy(), np.zeros(K, bool), 0, 0)
        valid = self.valid_rows(theta, robot)
        Z = np.where(valid[:, None], guesses, 0.0)
        steps = 0
        while True:
            z_next, worst, tip, direction = self._step(Z, theta)
            done = np.isfinite(worst) & (worst <= self.tolerance) & valid
            if done[valid].all() or steps >= self.max_steps:
                break
            Z = np.where(np.isfinite(z_next).all(axis=1, keepdims=True) & ~done[:, None], z_next, Z)
            steps += 1
        missed = np.flatnonzero(valid & ~done)
        for k in missed:
            z = self._rescue(k, theta, robot)
            if z is not None:
                Z[k] = z
        if missed.size:
            _, worst, tip, direction = self._step(Z, theta)
            done = np.isfinite(worst) & (worst <= self.tolerance) & valid
        tip = np.where(done[:, None], tip, np.nan)
        direction = np.where(done[:, None], direction, np.nan)
        return RowShapes(Z, tip, direction, done, steps + 1, int(missed.size))

    def _rescue(self, k: int, theta, robot: Robot):
        q = self.model_actuations(theta)[k]
        loads = self.model.unloaded_load_vector(None)
        if np.any(self.W[k] != loads):
            return None  # a loaded row is only solved by the mapped steps (no Loads object here)
        with backend.using("vm"):
            solution = self.model.solve(Actuation.from_q(q), None, robot=robot)
        return solution.unknowns if solution.converged else None

    def jacobians(self, theta, Z):
        """(tips (K,3), directions, d_tip (K,3,N), d_direction (K,3,N)) at the roots Z."""
        K = len(Z)
        f = self.kernels.mapped("jacobian", K)
        tip, direction, d_tip, d_direction = (np.asarray(v) for v in f(Z.T, self.Q.T, self.S.T, self.W.T, self.p0,
                                                                          self.R0, np.asarray(theta, dtype=float)))
        N = self.space.size
        return (tip.T, direction.T, d_tip.reshape(3, K, N).transpose(1, 0, 2),
                d_direction.reshape(3, K, N).transpose(1, 0, 2))
