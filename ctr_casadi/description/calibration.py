"""The calibration block of a robot: joint offsets and the registration of a measurement frame.

A real robot's encoders and its tracker do not share the model's zeros and frame. A
``Calibration`` holds what a fit to measured tips found (``ctr_casadi.calibrate`` writes it, the
robot file stores it):

* joint offsets: the model's actuation is the commanded one plus the offsets,
  ``alpha_model = alpha_commanded + alpha_offset`` and ``beta_model = beta_commanded + beta_offset``;
* the registration: a point ``r`` of the base frame is ``R r + t`` in the measurement frame;
* optional joint lags (friction at the transmission): a joint whose last commanded motion had the
  sign s (-1, 0 before its first motion, +1; a motion counts once it exceeds the dead band) lags
  its command by ``lag * s``: ``alpha_model = alpha_commanded + alpha_offset - rotation_lag * s``,
  the same for beta with ``translation_lag``. The signs come from the order of the commands
  (``ctr_casadi.calibrate.motion_signs``); with every lag 0 the order does not matter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .validation import real, vector

#: How far from orthonormal [max-abs entry of R^T R - I] a registration rotation may be: a file
#: written with 17 significant digits stays far below, a hand-typed rounded matrix above it.
ROTATION_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Calibration:
    """Joint offsets and base registration fitted to measurements (module docstring)."""

    alpha_offset: tuple[float, ...]
    """Added to each commanded base rotation [rad], innermost tube first."""
    beta_offset: tuple[float, ...]
    """Added to each commanded base position beta [m], innermost tube first."""
    rotation: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    """R (3 x 3, rows): base-frame directions in the measurement frame; a proper rotation."""
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """t [m]: the base frame's origin in the measurement frame."""
    notes: str = ""
    """Free text: the data it was fitted to, its residuals."""
    rotation_lag: tuple[float, ...] = ()
    """Lag of each rotation joint [rad] against its last motion's direction; () for none (zeros)."""
    translation_lag: tuple[float, ...] = ()
    """Lag of each translation joint [m] against its last motion's direction; () for none (zeros)."""
    rotation_dead_band: float = 1e-3
    """A rotation command must move back by more than this [rad] to flip its motion sign."""
    translation_dead_band: float = 1e-5
    """A translation command must move back by more than this [m] to flip its motion sign."""

    def __post_init__(self):
        alpha = vector("calibration.alpha_offset", self.alpha_offset)
        beta = vector("calibration.beta_offset", self.beta_offset, len(alpha))
        for name in ("rotation_lag", "translation_lag"):
            lag = vector(f"calibration.{name}", self.__dict__[name] or (0.0,) * len(alpha), len(alpha))
            object.__setattr__(self, name, lag)
        for name in ("rotation_dead_band", "translation_dead_band"):
            band = real(f"calibration.{name}", self.__dict__[name])
            if band < 0:
                raise ValueError(f"calibration.{name} must be >= 0, got {band:g}")
            object.__setattr__(self, name, band)
        try:
            rows = [vector(f"calibration.rotation[{k}]", row, 3) for k, row in enumerate(self.rotation)]
        except TypeError:
            raise ValueError(f"calibration.rotation must be 3 rows of 3 numbers, got {self.rotation!r}") from None
        if len(rows) != 3:
            raise ValueError(f"calibration.rotation must have 3 rows, got {len(rows)}")
        R = np.array(rows)
        error = np.abs(R.T @ R - np.eye(3)).max()
        if error > ROTATION_TOLERANCE or np.linalg.det(R) <= 0:
            raise ValueError(f"calibration.rotation must be a proper rotation (R^T R = I within {ROTATION_TOLERANCE:g}, "
                             f"det R = +1), got |R^T R - I| = {error:.3g}, det R = {np.linalg.det(R):.6g}")
        if not isinstance(self.notes, str):
            raise ValueError(f"calibration.notes must be a string, got {self.notes!r}")
        object.__setattr__(self, "alpha_offset", alpha)
        object.__setattr__(self, "beta_offset", beta)
        object.__setattr__(self, "rotation", tuple(rows))
        object.__setattr__(self, "translation", vector("calibration.translation", self.translation, 3))

    @property
    def n_tubes(self) -> int:
        return len(self.alpha_offset)

    @property
    def rotation_matrix(self) -> np.ndarray:
        return np.array(self.rotation)

    @property
    def has_lag(self) -> bool:
        return any(self.rotation_lag) or any(self.translation_lag)

    def model_actuation(self, q_commanded, motion_signs=None) -> np.ndarray:
        """(..., 2n) commanded [alpha | beta] -> the model's actuation: offsets added, and the lags
        times ``motion_signs`` ((..., 2n) of -1, 0, +1; None: no lag applied) subtracted."""
        q = np.asarray(q_commanded, dtype=float) + np.r_[self.alpha_offset, self.beta_offset]
        if motion_signs is None:
            return q
        return q - np.r_[self.rotation_lag, self.translation_lag] * np.asarray(motion_signs, dtype=float)

    def to_measurement_frame(self, points) -> np.ndarray:
        """(..., 3) base-frame points [m] -> the measurement frame: R r + t."""
        return np.asarray(points, dtype=float) @ self.rotation_matrix.T + np.asarray(self.translation)
