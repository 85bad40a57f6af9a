"""Robot description: tubes, the robot they form, and the actuation applied at their bases.

Everything is SI (m, rad, Pa, kg/m^3). Tubes are numbered innermost first (Python index 0 is
the paper's tube 1). The frozen dataclasses validate themselves on construction; every
violation is a ``ValueError`` that names the field and the rule it breaks.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .calibration import Calibration
from .validation import real, vector

#: Two arc lengths closer than this [m] count as equal in the ordering rules of the actuation
#: (coincident tips are valid; 0.155 - 0.1 and 0.135 - 0.08 differ by round-off only).
LENGTH_TOLERANCE = 1e-12

#: Above these a tube's value is almost surely in the wrong unit (mm for m, GPa for Pa): the tube
#: is still built, with one ``ImplausibleValueWarning`` that names the unit expected.
PLAUSIBLE_DIAMETER = 10e-3
PLAUSIBLE_LENGTH = 2.0
PLAUSIBLE_MODULUS = (1e6, 1e13)
#: Above this |alpha| [rad] (four turns) a base rotation is almost surely in degrees; a beta above
#: ``PLAUSIBLE_LENGTH`` is almost surely in mm. The actuation is still built, with one warning.
PLAUSIBLE_ROTATION = 8 * math.pi


class ImplausibleValueWarning(UserWarning):
    """A value that is valid but probably given in the wrong unit."""


def implausible_actuation(alpha: Sequence[float], beta: Sequence[float]) -> list[str]:
    """The unit warnings of an actuation (empty if plausible): the largest |alpha| over
    ``PLAUSIBLE_ROTATION`` ("alpha is in rad") and the largest beta over ``PLAUSIBLE_LENGTH``."""
    found = []
    k = int(np.argmax(np.abs(alpha))) if len(alpha) else 0
    if len(alpha) and abs(alpha[k]) > PLAUSIBLE_ROTATION:
        found.append(f"alpha is in rad: alpha[{k}] = {alpha[k]:.6g} (over four turns, {PLAUSIBLE_ROTATION:.4g} rad) "
                     f"looks like degrees ({math.radians(alpha[k]):.6g} rad)")
    k = int(np.argmax(np.abs(beta))) if len(beta) else 0
    if len(beta) and abs(beta[k]) > PLAUSIBLE_LENGTH:
        found.append(f"beta is in m: beta[{k}] = {beta[k]:.6g} m (over {PLAUSIBLE_LENGTH:g} m) looks like mm "
                     f"({beta[k] * 1e-3:.6g} m)")
    return found


def beta_unit_hint(beta: Sequence[float]) -> str:
    """" (beta is in m: 120 looks like mm)" for a beta error whose numbers suggest mm, else ""."""
    largest = max(beta, key=abs, default=0.0)
    return f" (beta is in m: {largest:.6g} looks like mm)" if abs(largest) > PLAUSIBLE_LENGTH else ""


def mm(length: float) -> str:
    """A length [m] as text in millimetres, the unit a user thinks in for tube dimensions."""
    return f"{length * 1e3:.6g} mm"


#: Design parameters of one tube, in the order they appear in a model's design vector ``p``.
TUBE_PARAMETERS = (
    "inner_diameter",
    "outer_diameter",
    "straight_length",
    "curved_length",
    "precurvature",
    "youngs_modulus",
    "shear_modulus",
    "density",
)


@dataclass(frozen=True)
class Tube:
    """One pre-curved superelastic tube: a straight part followed by a curved distal part."""

    inner_diameter: float
    """Inner diameter ID [m], >= 0 and < outer_diameter (0 makes a solid rod)."""
    outer_diameter: float
    """Outer diameter OD [m], > 0."""
    straight_length: float
    """Straight length Ls [m], >= 0, from the tube's base to the start of its curvature."""
    curved_length: float
    """Curved length Lc [m], >= 0, at the distal end; Ls + Lc must be > 0."""
    precurvature: float
    """Constant precurvature kappa* [1/m] over the curved part (any sign, 0 for a straight tube)."""
    youngs_modulus: float
    """Young's modulus E [Pa], > 0."""
    shear_modulus: float
    """Shear modulus G [Pa], > 0."""
    density: float = 6450.0
    """Mass density rho [kg/m^3], >= 0 (NiTi: 6450). Used for self-weight only."""
    name: str = ""
    """An optional label ("inner", "middle"): named in error messages and robot files, no physics."""

    def __post_init__(self):
        for name in TUBE_PARAMETERS:
            object.__setattr__(self, name, real(name, getattr(self, name)))
        if not isinstance(self.name, str):
            raise ValueError(f"name must be a string, got {self.name!r}")
        if self.outer_diameter <= 0:
            raise ValueError(f"outer_diameter must be > 0, got {mm(self.outer_diameter)}")
        if self.inner_diameter < 0:
            raise ValueError(f"inner_diameter must be >= 0, got {mm(self.inner_diameter)}")
        if self.inner_diameter >= self.outer_diameter:
            raise ValueError(
                f"inner_diameter must be < outer_diameter, got ID = {mm(self.inner_diameter)} "
                f">= OD = {mm(self.outer_diameter)}"
            )
        for name in ("straight_length", "curved_length"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {mm(getattr(self, name))}")
        if self.length <= 0:
            raise ValueError("straight_length + curved_length must be > 0 (a tube of zero length)")
        self._warn_if_implausible()
        for name in ("youngs_modulus", "shear_modulus"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name):.6g} Pa")
        if self.density < 0:
            raise ValueError(f"density must be >= 0, got {self.density:.6g} kg/m^3")

    def _warn_if_implausible(self) -> None:
        for name in ("inner_diameter", "outer_diameter"):
            value = getattr(self, name)
            if value > PLAUSIBLE_DIAMETER:
                warnings.warn(f"{name} = {value:g} m ({mm(value)}) is implausible for a concentric tube "
                              f"(over {mm(PLAUSIBLE_DIAMETER)}): diameters are in metres",
                              ImplausibleValueWarning, stacklevel=4)
        for name in ("straight_length", "curved_length"):
            value = getattr(self, name)
            if value > PLAUSIBLE_LENGTH:
                warnings.warn(f"{name} = {value:g} m is implausible for a concentric tube (over "
                              f"{PLAUSIBLE_LENGTH:g} m): lengths are in metres", ImplausibleValueWarning, stacklevel=4)
        low, high = PLAUSIBLE_MODULUS
        for name in ("youngs_modulus", "shear_modulus"):
            value = getattr(self, name)
            if value > 0 and not low <= value <= high:
                warnings.warn(f"{name} = {value:g} Pa is implausible (outside {low:g}..{high:g} Pa): moduli are "
                              f"in Pa (NiTi: E = 70e9)", ImplausibleValueWarning, stacklevel=4)

    @property
    def length(self) -> float:
        """Total length L = Ls + Lc [m]."""
        return self.straight_length + self.curved_length

    @property
    def second_moment(self) -> float:
        """Area moment of inertia I = pi (OD^4 - ID^4) / 64 [m^4]."""
        return math.pi * (self.outer_diameter**4 - self.inner_diameter**4) / 64.0

    @property
    def bending_stiffness(self) -> float:
        """E I [N m^2]."""
        return self.youngs_modulus * self.second_moment

    @property
    def torsional_stiffness(self) -> float:
        """G J [N m^2], J = 2 I."""
        return self.shear_modulus * 2.0 * self.second_moment

    @property
    def area(self) -> float:
        """Cross-section area [m^2]."""
        return math.pi * (self.outer_diameter**2 - self.inner_diameter**2) / 4.0

    def parameters(self) -> np.ndarray:
        """The tube's design parameters in ``TUBE_PARAMETERS`` order."""
        return np.array([getattr(self, name) for name in TUBE_PARAMETERS])


@dataclass(frozen=True)
class Robot:
    """Concentric tubes, innermost first. Tube i must fit inside tube i+1.

    ``Robot.from_file(path)`` and ``robot.to_file(path)`` read and write TOML robot files
    (docs/robot-file.md); they are defined in ``robot_file.py`` and attached there, since this
    module cannot import it (robot_file builds Robots: an import cycle)."""

    tubes: tuple[Tube, ...]
    """The tubes, innermost first (index 0 is the paper's tube 1)."""
    name: str = ""
    """An optional name of the robot (robot files, plots, recordings); no physics."""
    notes: str = ""
    """Free text: where the values come from, what was measured, by whom."""
    calibration: Calibration | None = None
    """Joint offsets and base registration fitted to measurements (``ctr_casadi.calibrate``);
    None for a robot described by its nominal values only."""

    def __post_init__(self):
        for label in ("name", "notes"):
            if not isinstance(getattr(self, label), str):
                raise ValueError(f"{label} must be a string, got {getattr(self, label)!r}")
        if self.calibration is not None and not isinstance(self.calibration, Calibration):
            raise ValueError(f"calibration must be a Calibration or None, got {type(self.calibration).__name__}")
        if isinstance(self.tubes, Tube):
            raise ValueError("tubes must be a sequence of Tube (innermost first), got a single Tube")
        try:
            tubes = tuple(self.tubes)
        except TypeError:
            raise ValueError(f"tubes must be a sequence of Tube, got {self.tubes!r}") from None
        if len(tubes) == 0:
            raise ValueError("tubes must contain at least one Tube")
        for k, tube in enumerate(tubes):
            if not isinstance(tube, Tube):
                raise ValueError(f"tubes[{k}] must be a Tube, got {type(tube).__name__}")
        for k in range(len(tubes) - 1):
            if tubes[k].outer_diameter >= tubes[k + 1].inner_diameter:
                raise ValueError(
                    f"tubes must nest: outer_diameter of tubes[{k}] ({mm(tubes[k].outer_diameter)}) "
                    f"must be < inner_diameter of tubes[{k + 1}] ({mm(tubes[k + 1].inner_diameter)})"
                )
        if self.calibration is not None and self.calibration.n_tubes != len(tubes):
            raise ValueError(f"calibration has offsets for {self.calibration.n_tubes} tubes, the robot has {len(tubes)}")
        object.__setattr__(self, "tubes", tubes)

    @property
    def n_tubes(self) -> int:
        return len(self.tubes)

    def design_vector(self) -> np.ndarray:
        """All tubes' design parameters, tube by tube in ``TUBE_PARAMETERS`` order (8 n values)."""
        return np.concatenate([tube.parameters() for tube in self.tubes])

    @staticmethod
    def from_design_vector(p: Sequence[float]) -> "Robot":
        """The inverse of ``design_vector`` (validates the result)."""
        p = np.asarray(p, dtype=float).ravel()
        width = len(TUBE_PARAMETERS)
        if p.size == 0 or p.size % width:
            raise ValueError(f"design vector length must be a positive multiple of {width}, got {p.size}")
        return Robot(tuple(Tube(*p[k : k + width]) for k in range(0, p.size, width)))


@dataclass(frozen=True)
class Actuation:
    """Base rotations and translations of the tubes (docs/conventions.md).

    The base of tube i is at s = -beta_i; its tip at l_i = L_i - beta_i.
    """

    alpha: tuple[float, ...]
    """Rotation alpha_i [rad] applied at the base of each tube (innermost first)."""
    beta: tuple[float, ...]
    """Base position beta_i >= 0 [m] of each tube behind the base plate (innermost first)."""

    def __post_init__(self):
        alpha = vector("alpha", self.alpha)
        beta = vector("beta", self.beta)
        if len(alpha) != len(beta):
            # Without the robot, the shorter vector is the likelier one to be missing an entry.
            short, length = ("beta", len(alpha)) if len(beta) < len(alpha) else ("alpha", len(beta))
            raise ValueError(f"alpha and beta need one entry per tube each, got {len(alpha)} alpha and "
                             f"{len(beta)} beta values ({short} must have length {length})")
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "beta", beta)
        self.warn_if_implausible()

    def warn_if_implausible(self) -> None:
        """One ``ImplausibleValueWarning`` per field whose value suggests the wrong unit (degrees
        for rad, mm for m: ``implausible_actuation``); the actuation stays valid."""
        for message in implausible_actuation(self.alpha, self.beta):
            warnings.warn(message, ImplausibleValueWarning, stacklevel=4)

    @property
    def q(self) -> np.ndarray:
        """The actuation as one vector [alpha_1..alpha_n, beta_1..beta_n]."""
        return np.array(self.alpha + self.beta)

    @staticmethod
    def from_q(q: Sequence[float]) -> "Actuation":
        q = np.asarray(q, dtype=float).ravel()
        if q.size % 2:
            raise ValueError(f"actuation vector q must have even length 2n, got {q.size}")
        n = q.size // 2
        return Actuation(tuple(q[:n]), tuple(q[n:]))

    def validate_for(self, robot: Robot) -> None:
        """Raise ``ValueError`` unless this actuation is valid for ``robot`` (docs/conventions.md)."""
        n = robot.n_tubes
        if len(self.alpha) != n:
            raise ValueError(f"alpha must have length {n} (one per tube), got {len(self.alpha)}")
        if len(self.beta) != n:
            raise ValueError(f"beta must have length {n} (one per tube), got {len(self.beta)}")
        b = self.beta
        for k in range(n):
            if b[k] < 0:
                raise ValueError(f"beta must be >= 0, got beta[{k}] = {mm(b[k])} (the base of a tube is behind the base "
                                 f"plate){beta_unit_hint(b)}")
        for k in range(n - 1):
            if b[k] < b[k + 1] - LENGTH_TOLERANCE:
                raise ValueError(
                    f"beta must be non-increasing from the innermost tube out "
                    f"(beta[{k}] >= beta[{k + 1}]), got {mm(b[k])} < {mm(b[k + 1])}{beta_unit_hint(b)}"
                )
        tips = self.tip_arc_lengths(robot)
        for k in range(n):
            if tips[k] <= 0 and (k == n - 1 or tips[k] < tips[k + 1] - LENGTH_TOLERANCE):
                outermost = "the outermost tube's tip" if k == n - 1 else f"tube {k}'s tip"
                raise ValueError(
                    f"{outermost} must lie beyond the base plate: it is {mm(-tips[k])} behind it "
                    f"(l = L - beta = {mm(robot.tubes[k].length)} - {mm(b[k])}){beta_unit_hint(b)}"
                )
        for k in range(n - 1):
            if tips[k] < tips[k + 1] - LENGTH_TOLERANCE:
                raise ValueError(
                    f"tube tips must be non-increasing from the innermost tube out: tube {k}'s tip "
                    f"(l = L - beta = {mm(tips[k])}) lies behind tube {k + 1}'s ({mm(tips[k + 1])}){beta_unit_hint(b)}"
                )

    def tip_arc_lengths(self, robot: Robot) -> np.ndarray:
        """Arc length l_i = L_i - beta_i of each tube's tip [m]."""
        return np.array([t.length - b for t, b in zip(robot.tubes, self.beta)])


def invalid_actuations(Q: np.ndarray, robot: Robot) -> np.ndarray:
    """Row mask of a (K, 2n) float array [alpha | beta]: True where a row breaks a rule of
    ``Actuation.validate_for`` (non-finite values, beta < 0, beta increasing from the innermost
    tube out, tips l_i = L_i - beta_i increasing outward, the outermost tip not beyond the base)."""
    n = robot.n_tubes
    beta = Q[:, n:]
    tips = np.array([tube.length for tube in robot.tubes]) - beta
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(Q).all(axis=1) | (beta < 0).any(axis=1) | (tips[:, -1] <= 0)
        bad |= (beta[:, :-1] < beta[:, 1:] - LENGTH_TOLERANCE).any(axis=1)
        bad |= (tips[:, :-1] < tips[:, 1:] - LENGTH_TOLERANCE).any(axis=1)
    return bad


def validate_actuations(actuations, robot: Robot, what: str = "actuations") -> np.ndarray:
    """Check every row of a (K, 2n) array [alpha | beta] by the rules of
    ``Actuation.validate_for``, vectorized (``invalid_actuations``). Raises ``ValueError`` naming
    the first offending row, ``<what>[k]``, with the rule it breaks (``validate_for``'s own
    message); returns the array as float64."""
    n = robot.n_tubes
    try:
        Q = np.asarray(actuations, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (K, {2 * n}) array [alpha | beta] of numbers") from None
    if Q.ndim != 2 or Q.shape[1] != 2 * n:
        raise ValueError(f"{what} must be a (K, {2 * n}) array [alpha | beta], got shape {Q.shape}")
    rows = np.flatnonzero(invalid_actuations(Q, robot))
    if rows.size:
        k = int(rows[0])
        try:
            with warnings.catch_warnings():  # the error names the unit ("beta is in m") if it is the cause
                warnings.simplefilter("ignore", ImplausibleValueWarning)
                Actuation.from_q(Q[k]).validate_for(robot)
        except ValueError as error:
            raise ValueError(f"{what}[{k}]: {error} ({rows.size} of {len(Q)} rows break the actuation rules)") from None
        raise RuntimeError(f"{what}[{k}]: the vectorized actuation rules disagree with Actuation.validate_for")
    return Q
