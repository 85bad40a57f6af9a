"""Measured tips: what a calibration is fitted to, and its CSV form.

CSV columns (a header row, one row per measurement, SI units, tubes innermost first as everywhere
in ctr_casadi):

    alpha_0_rad .. alpha_<n-1>_rad     commanded base rotations (our convention: docs/conventions.md)
    beta_0_m .. beta_<n-1>_m           commanded base positions beta_i >= 0 behind the base plate [m]
    tip_x_m, tip_y_m, tip_z_m          the measured tip position in the measurement frame [m]
    tip_direction_x .. _z              optional: the measured tip tangent (unit vector), same frame
    motion_sign_0 .. _<2n-1>           optional: each joint's motion sign (``motion_signs``), in the
                                       [alpha | beta] order of the actuations

Other columns (a time stamp, notes) are ignored. The commanded actuation need not be valid for
the nominal robot by itself: the joint offsets are added before the model sees it.

Motion signs (what a joint lag, ``parameters`` ``rotation_lag`` / ``translation_lag``, needs): per
row and joint, s in {-1, 0, +1}, the direction of the joint's last COMMANDED motion, a function of
the commanded history only (a controller knows it). ``motion_signs`` derives them from the rows'
order with a dead band: the sign turns to +1 (-1) once the command has risen (fallen) by more than
the dead band from the extreme it reached since the last turn; it is 0 until the first such motion
(no history known: no lag). Rotation changes are wrapped to (-pi, pi] (a command that jumps by
about 2 pi is a small motion written modulo 2 pi). A ``MeasuredTips`` without signs gets them
from its rows' order in ``calibrate``; rows cut out of a longer trajectory (a held-out tail) keep
the signs of the whole history when taken by ``MeasuredTips.rows`` from a data set that has them.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

POSITION_COLUMNS = ("tip_x_m", "tip_y_m", "tip_z_m")
SIGN_PREFIX = "motion_sign_"
DIRECTION_COLUMNS = ("tip_direction_x", "tip_direction_y", "tip_direction_z")


def actuation_columns(n_tubes: int) -> list[str]:
    return [f"alpha_{i}_rad" for i in range(n_tubes)] + [f"beta_{i}_m" for i in range(n_tubes)]


def _array(name: str, value, columns: int) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers") from None
    if array.ndim != 2 or (columns and array.shape[1] != columns) or array.shape[0] == 0:
        raise ValueError(f"{name} must be a (K, {columns or '2n'}) array with K >= 1, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        row = int(np.flatnonzero(~np.isfinite(array).all(axis=1))[0])
        raise ValueError(f"{name} must be finite, row {row} is not")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class MeasuredTips:
    """K measured tip poses and the actuations commanded when they were measured."""

    actuations: np.ndarray
    """(K, 2n) commanded [alpha | beta] [rad, m], innermost tube first."""
    tip_positions: np.ndarray
    """(K, 3) measured tip positions [m] in the measurement frame."""
    tip_directions: np.ndarray | None = None
    """(K, 3) measured unit tip tangents in the measurement frame, or None."""
    motion_signs: np.ndarray | None = None
    """(K, 2n) each joint's last motion direction, -1, 0 or +1 (module docstring), or None: derived
    from the rows' order by ``calibrate``."""

    def __post_init__(self):
        Q = _array("actuations", self.actuations, 0)
        if Q.shape[1] % 2:
            raise ValueError(f"actuations must have 2n columns [alpha | beta], got {Q.shape[1]}")
        tips = _array("tip_positions", self.tip_positions, 3)
        if len(tips) != len(Q):
            raise ValueError(f"tip_positions must have one row per actuation ({len(Q)}), got {len(tips)}")
        object.__setattr__(self, "actuations", Q)
        object.__setattr__(self, "tip_positions", tips)
        if self.tip_directions is not None:
            directions = _array("tip_directions", self.tip_directions, 3)
            if len(directions) != len(Q):
                raise ValueError(f"tip_directions must have one row per actuation ({len(Q)}), got {len(directions)}")
            norms = np.linalg.norm(directions, axis=1)
            if np.any(np.abs(norms - 1) > 1e-3):
                raise ValueError(f"tip_directions must be unit vectors (|d| = 1 within 1e-3), row "
                                 f"{int(np.argmax(np.abs(norms - 1)))} has |d| = {norms.max():.6g}")
            object.__setattr__(self, "tip_directions", directions)
        if self.motion_signs is not None:
            signs = _array("motion_signs", self.motion_signs, Q.shape[1])
            if len(signs) != len(Q):
                raise ValueError(f"motion_signs must have one row per actuation ({len(Q)}), got {len(signs)}")
            if not np.isin(signs, (-1.0, 0.0, 1.0)).all():
                raise ValueError("motion_signs must be -1, 0 or +1")
            object.__setattr__(self, "motion_signs", signs)

    def __len__(self) -> int:
        return len(self.actuations)

    @property
    def n_tubes(self) -> int:
        return self.actuations.shape[1] // 2

    def rows(self, index) -> "MeasuredTips":
        """The measurements at ``index`` (a slice, mask or index array)."""
        directions = None if self.tip_directions is None else self.tip_directions[index]
        signs = None if self.motion_signs is None else self.motion_signs[index]
        return MeasuredTips(self.actuations[index], self.tip_positions[index], directions, signs)

    def with_motion_signs(self, rotation_dead_band: float = 1e-3, translation_dead_band: float = 1e-5) -> "MeasuredTips":
        """These rows with ``motion_signs`` derived from their order (kept if they have them)."""
        if self.motion_signs is not None:
            return self
        signs = motion_signs(self.actuations, rotation_dead_band, translation_dead_band)
        return MeasuredTips(self.actuations, self.tip_positions, self.tip_directions, signs)


def motion_signs(actuations, rotation_dead_band: float = 1e-3, translation_dead_band: float = 1e-5) -> np.ndarray:
    """(K, 2n) the last-motion sign of every joint of the (K, 2n) commanded rows in their order
    (module docstring: dead bands [rad], [m]; 0 until a joint first moves beyond its dead band)."""
    Q = _array("actuations", actuations, 0)
    for name, band in (("rotation_dead_band", rotation_dead_band), ("translation_dead_band", translation_dead_band)):
        if not (isinstance(band, (int, float)) and np.isfinite(band) and band >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {band!r}")
    n = Q.shape[1] // 2
    signs = np.zeros_like(Q)
    for j in range(Q.shape[1]):
        band, sign, extreme = (rotation_dead_band if j < n else translation_dead_band), 0.0, Q[0, j]
        for k in range(1, len(Q)):
            move = Q[k, j] - extreme
            if j < n:
                move = (move + np.pi) % (2 * np.pi) - np.pi
            if sign != 0 and sign * move >= 0:
                extreme = Q[k, j]  # still moving the same way: follow the extreme
            elif abs(move) > band:
                sign, extreme = float(np.sign(move)), Q[k, j]
            signs[k, j] = sign
    signs.setflags(write=False)
    return signs


def read_measured_tips(path, n_tubes: int | None = None) -> MeasuredTips:
    """A ``MeasuredTips`` from a CSV in the columns of the module docstring; ``n_tubes`` is
    counted from the alpha columns unless given."""
    path = Path(path)
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = reader.fieldnames or []
        rows = list(reader)
    if n_tubes is None:
        n_tubes = sum(1 for name in header if name.startswith("alpha_") and name.endswith("_rad"))
    if n_tubes < 1:
        raise ValueError(f"{path}: no alpha_<i>_rad columns (module ctr_casadi.calibrate.data names the columns)")
    needed = actuation_columns(n_tubes) + list(POSITION_COLUMNS)
    missing = [name for name in needed if name not in header]
    if missing:
        raise ValueError(f"{path}: missing columns {', '.join(missing)}")
    if not rows:
        raise ValueError(f"{path}: no data rows")

    def table(columns):
        try:
            return np.array([[float(row[c]) for c in columns] for row in rows])
        except (TypeError, ValueError):
            raise ValueError(f"{path}: columns {', '.join(columns)} must hold numbers") from None

    directions = table(DIRECTION_COLUMNS) if all(c in header for c in DIRECTION_COLUMNS) else None
    sign_columns = [f"{SIGN_PREFIX}{j}" for j in range(2 * n_tubes)]
    signs = table(sign_columns) if all(c in header for c in sign_columns) else None
    return MeasuredTips(table(actuation_columns(n_tubes)), table(POSITION_COLUMNS), directions, signs)


def write_measured_tips(path, data: MeasuredTips) -> None:
    """``data`` as a CSV that ``read_measured_tips`` reads back (17 significant digits)."""
    columns = actuation_columns(data.n_tubes) + list(POSITION_COLUMNS)
    blocks = [data.actuations, data.tip_positions]
    if data.tip_directions is not None:
        columns += list(DIRECTION_COLUMNS)
        blocks.append(data.tip_directions)
    if data.motion_signs is not None:
        columns += [f"{SIGN_PREFIX}{j}" for j in range(2 * data.n_tubes)]
        blocks.append(data.motion_signs)
    values = np.hstack(blocks)
    with Path(path).open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        writer.writerows([[f"{v:.17g}" for v in row] for row in values])
