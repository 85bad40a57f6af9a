"""The named physical parameters a calibration may fit, and their map onto the model's inputs.

One full parameter vector theta (``ParameterSpace.names``, always all of them, so that the
compiled row kernel does not depend on which are free) holds, tube by tube (innermost first,
``_<i>`` the tube index):

* ``precurvature_<i>`` [1/m]: kappa_i;
* ``stiffness_<i>`` [-]: the factor on the nominal Young's modulus E_i (bending stiffness EI_i
  relative to its nominal value; with no external load only the RATIOS of the tubes' stiffnesses
  shape the robot, so one tube is the reference: free at most n - 1 of them, or the
  identifiability check holds one);
* ``straight_length_<i>``, ``curved_length_<i>`` [m];
* ``alpha_offset_<i>`` [rad]: the joint offset of tube i's rotation, which is the same thing as a
  rotation of that tube's precurvature plane (the model has no other precurvature direction);
* ``beta_offset_<i>`` [m]: the joint offset of tube i's translation;
* ``rotation_lag_<i>`` [rad] >= 0: the direction-dependent lag of tube i's rotation joint
  (transmission backlash / torsional friction dead band): the model sees
  alpha_i = alpha_commanded + alpha_offset_i - rotation_lag_i s_i, s_i in {-1, 0, +1} the sign of
  the tube's last commanded rotation (``data.motion_signs``; a row's sign is data, not a parameter;
  the model's graph sees the lag through q, so its derivatives are d/d alpha times -s_i, exact);
* ``translation_lag_<i>`` [m] >= 0: the same for the translation, beta_i = beta_commanded +
  beta_offset_i - translation_lag_i s_(n+i). Both are 0 nominally, not part of the robot's
  ``Calibration`` block, and kept >= 0 by ``calibrate`` (one fitted below 0 is held at 0);

and, for the whole robot,

* ``poisson_ratio`` [-]: nu in G_i = E_i / (2 (1 + nu_i)) (J = 2 I, so GJ = EI / (1 + nu)); the
  nominal value is the mean of the tubes' nominal nu_i = E_i / (2 G_i) - 1 and each tube keeps its
  own difference to it (equal nominal nu: G_i = E_i / (2 (1 + nu)));
* ``rotation_0..2`` [-]: the registration rotation as a Cayley (Gibbs) vector g, minimal and
  smooth everywhere (angle 2 atan |g|, no singularity at 0): R = R0 C(g), C(g) = (I - [g]x)^-1
  (I + [g]x), R0 the nominal registration;
* ``translation_0..2`` [m]: t, a base-frame point r is ``R r + t`` in the measurement frame.

Group names select several at once: ``precurvature`` (all tubes), ``stiffness``, ...,
``registration`` (the six rotation and translation entries).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..description.calibration import Calibration
from ..description.robot import Robot, Tube

TUBE_FIELDS = ("precurvature", "stiffness", "straight_length", "curved_length", "alpha_offset", "beta_offset",
               "rotation_lag", "translation_lag")
GLOBAL_FIELDS = ("poisson_ratio",) + tuple(f"rotation_{k}" for k in range(3)) + tuple(f"translation_{k}" for k in range(3))
#: Design-vector entries (``TUBE_PARAMETERS`` order) of the fields that change the design.
_DESIGN_INDEX = {"inner_diameter": 0, "outer_diameter": 1, "straight_length": 2, "curved_length": 3,
                 "precurvature": 4, "youngs_modulus": 5, "shear_modulus": 6}


def cayley(g):
    """C(g) = (I - [g]x)^-1 (I + [g]x) for a CasADi 3-vector or numpy array: a rotation by
    2 atan|g| about g, written out (closed form: I + 2 ([g]x + [g]x^2) / (1 + |g|^2))."""
    lib = ca if isinstance(g, (ca.SX, ca.MX, ca.DM)) else np
    G = lib.vertcat(lib.horzcat(0, -g[2], g[1]), lib.horzcat(g[2], 0, -g[0]), lib.horzcat(-g[1], g[0], 0)) \
        if lib is ca else np.array([[0, -g[2], g[1]], [g[2], 0, -g[0]], [-g[1], g[0], 0]])
    eye = ca.DM.eye(3) if lib is ca else np.eye(3)
    return eye + 2 * (G + G @ G) / (1 + g[0] ** 2 + g[1] ** 2 + g[2] ** 2)


def cayley_vector(R: np.ndarray) -> np.ndarray:
    """The inverse of ``cayley``: g = vee(R - R^T) / (1 + trace R) (rotations below pi)."""
    R = np.asarray(R, dtype=float)
    return np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (1.0 + np.trace(R))


@dataclass(frozen=True)
class ParameterSpace:
    """The full parameter vector of one robot: names, nominal values, scales and bounds."""

    robot: Robot
    """The nominal robot (its ``calibration``, if any, gives the nominal offsets and registration)."""

    @property
    def n_tubes(self) -> int:
        return self.robot.n_tubes

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"{field}_{i}" for field in TUBE_FIELDS for i in range(self.n_tubes)) + GLOBAL_FIELDS

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def lag_names(self) -> tuple[str, ...]:
        return tuple(f"{field}_{i}" for field in ("rotation_lag", "translation_lag") for i in range(self.n_tubes))

    def index(self, name: str) -> int:
        return self.names.index(name)

    def select(self, free) -> tuple[str, ...]:
        """Names (or group names) -> the parameter names, in ``names`` order; ValueError on an
        unknown name."""
        if isinstance(free, str):
            free = (free,)
        groups = {field: [f"{field}_{i}" for i in range(self.n_tubes)] for field in TUBE_FIELDS}
        groups.update(rotation=[f"rotation_{k}" for k in range(3)], translation=[f"translation_{k}" for k in range(3)])
        groups["registration"] = groups["rotation"] + groups["translation"]
        chosen = set()
        for name in free:
            if not isinstance(name, str) or (name not in groups and name not in self.names):
                raise ValueError(f"free must name parameters of {', '.join(self.names)} or the groups "
                                 f"{', '.join(groups)}; got {name!r}")
            chosen.update(groups.get(name, [name]))
        return tuple(name for name in self.names if name in chosen)

    def _nominal_poisson(self) -> np.ndarray:
        return np.array([t.youngs_modulus / (2 * t.shear_modulus) - 1 for t in self.robot.tubes])

    def nominal(self) -> np.ndarray:
        """theta of the nominal robot (offsets from its calibration, registration g = 0)."""
        tubes, cal = self.robot.tubes, self.robot.calibration
        values = {"precurvature": [t.precurvature for t in tubes], "stiffness": [1.0] * len(tubes),
                  "straight_length": [t.straight_length for t in tubes], "curved_length": [t.curved_length for t in tubes],
                  "alpha_offset": list(cal.alpha_offset) if cal else [0.0] * len(tubes),
                  "beta_offset": list(cal.beta_offset) if cal else [0.0] * len(tubes),
                  "rotation_lag": list(cal.rotation_lag) if cal else [0.0] * len(tubes),
                  "translation_lag": list(cal.translation_lag) if cal else [0.0] * len(tubes)}
        theta = [v for field in TUBE_FIELDS for v in values[field]]
        theta += [float(self._nominal_poisson().mean())] + [0.0] * 3
        theta += list(cal.translation) if cal else [0.0] * 3
        return np.array(theta, dtype=float)

    def scales(self) -> np.ndarray:
        """The typical size of each parameter (its unit of the scaled problem and of the
        identifiability rule "std > max_relative_std x scale"): |kappa| (at least 1/m), 1 for the
        stiffness factors, the tube length for lengths, 1 rad, 10 mm, 0.1 rad and 1 mm for the lags,
        0.3 for nu, 0.1 for g, 10 mm."""
        length = np.array([t.length for t in self.robot.tubes])
        kappa = np.maximum(np.abs([t.precurvature for t in self.robot.tubes]), 1.0)
        per_tube = [kappa, np.ones(self.n_tubes), length, length, np.ones(self.n_tubes), np.full(self.n_tubes, 0.01),
                    np.full(self.n_tubes, 0.1), np.full(self.n_tubes, 1e-3)]
        return np.concatenate(per_tube + [[0.3], [0.1] * 3, [0.01] * 3])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Physical bounds: kappa keeps its sign (within 0..3 x nominal, or +-1/length for a
        straight tube), stiffness factors 0.05..20, lengths 0.5..1.5 x nominal (>= 0), nu in
        [0, 0.5], |g| entries <= 1 (90 degrees), offsets, lags and translations unbounded (a lag is
        >= 0, kept so by ``calibrate`` holding one fitted below 0 at 0, not by a bound: a start on
        the bound stalls the trust-region fit when the cost pulls across it)."""
        n, theta = self.n_tubes, self.nominal()
        low, high = np.full(self.size, -np.inf), np.full(self.size, np.inf)
        for i, tube in enumerate(self.robot.tubes):
            k = self.index(f"precurvature_{i}")
            span = 3 * abs(tube.precurvature) if tube.precurvature else 1.0 / tube.length
            low[k], high[k] = (0.0, span) if tube.precurvature > 0 else (-span, 0.0) if tube.precurvature < 0 else (-span, span)
            low[self.index(f"stiffness_{i}")], high[self.index(f"stiffness_{i}")] = 0.05, 20.0
            for field in ("straight_length", "curved_length"):
                k = self.index(f"{field}_{i}")
                low[k], high[k] = 0.5 * theta[k], 1.5 * theta[k] + (tube.length if theta[k] == 0 else 0.0)
        k = self.index("poisson_ratio")
        low[k], high[k] = 0.0, 0.5
        for j in range(3):
            low[self.index(f"rotation_{j}")], high[self.index(f"rotation_{j}")] = -1.0, 1.0
        del n
        return low, high

    # --- the map onto the model's inputs ----------------------------------------------------
    def split(self, theta):
        """Per-field pieces of theta (CasADi or numpy): {field: n values, global name: value}."""
        n = self.n_tubes
        parts = {field: theta[k * n:(k + 1) * n] for k, field in enumerate(TUBE_FIELDS)}
        base = len(TUBE_FIELDS) * n
        parts["poisson_ratio"] = theta[base]
        parts["rotation"] = theta[base + 1:base + 4]
        parts["translation"] = theta[base + 4:base + 7]
        return parts

    def design(self, theta, p0):
        """The design vector p(theta) from the nominal one p0 (CasADi symbols or numbers)."""
        parts, width, n = self.split(theta), 8, self.n_tubes
        entries = [p0[k] for k in range(width * n)]
        # each tube's nominal nu from p0 itself (not baked in: the compiled kernel fits any robot)
        nu0 = [p0[width * i + 5] / (2 * p0[width * i + 6]) - 1 for i in range(n)]
        shift = parts["poisson_ratio"] - sum(nu0) / n
        for i in range(self.n_tubes):
            youngs = p0[width * i + _DESIGN_INDEX["youngs_modulus"]] * parts["stiffness"][i]
            new = {"straight_length": parts["straight_length"][i], "curved_length": parts["curved_length"][i],
                   "precurvature": parts["precurvature"][i], "youngs_modulus": youngs,
                   "shear_modulus": youngs / (2 * (1 + nu0[i] + shift))}
            for field, value in new.items():
                entries[width * i + _DESIGN_INDEX[field]] = value
        return ca.vertcat(*entries) if isinstance(theta, (ca.SX, ca.MX)) else np.array([float(e) for e in entries])

    def actuation_offset(self, theta, signs=None):
        """What is added to a commanded q (2n): [alpha offsets | beta offsets] of theta minus the
        lags times the row's motion ``signs`` (2n, or (K, 2n) rows for numbers; None: no lag)."""
        parts = self.split(theta)
        if isinstance(theta, (ca.SX, ca.MX)):
            offset = ca.vertcat(parts["alpha_offset"], parts["beta_offset"])
            lag = ca.vertcat(parts["rotation_lag"], parts["translation_lag"])
            return offset if signs is None else offset - lag * signs
        offset = np.concatenate([parts["alpha_offset"], parts["beta_offset"]])
        lag = np.concatenate([parts["rotation_lag"], parts["translation_lag"]])
        return offset if signs is None else offset - lag * np.asarray(signs, dtype=float)

    def nominal_rotation(self) -> np.ndarray:
        cal = self.robot.calibration
        return np.eye(3) if cal is None else cal.rotation_matrix

    def registration(self, theta, R0=None):
        """(R, t) of theta: R = R0 C(g), R0 the nominal registration (given, e.g. a symbol of
        the compiled kernel, or ``nominal_rotation()``)."""
        parts = self.split(theta)
        R0 = self.nominal_rotation() if R0 is None else R0
        return R0 @ cayley(parts["rotation"]), parts["translation"]

    def robot_at(self, theta, notes: str = "", dead_bands: tuple[float, float] = (1e-3, 1e-5)) -> Robot:
        """The calibrated ``Robot`` at theta: tubes with the fitted design, and a ``Calibration``
        block with the offsets, the registration and the joint lags (with the motion signs'
        ``dead_bands`` [rad], [m] they were fitted with)."""
        theta = np.asarray(theta, dtype=float)
        p = self.design(theta, self.robot.design_vector())
        tubes = tuple(Tube(*p[8 * i:8 * i + 8], name=t.name) for i, t in enumerate(self.robot.tubes))
        R, t = self.registration(theta)
        offset = self.actuation_offset(theta)
        n = self.n_tubes
        R = _orthonormal(np.asarray(R, dtype=float))
        parts = self.split(theta)
        calibration = Calibration(tuple(offset[:n]), tuple(offset[n:]), tuple(map(tuple, R)), tuple(np.ravel(t)), notes,
                                  rotation_lag=tuple(parts["rotation_lag"]), translation_lag=tuple(parts["translation_lag"]),
                                  rotation_dead_band=dead_bands[0], translation_dead_band=dead_bands[1])
        return Robot(tubes, name=self.robot.name, notes=self.robot.notes, calibration=calibration)


def _orthonormal(R: np.ndarray) -> np.ndarray:
    """The nearest rotation (SVD): removes the round-off of C(g) so the Calibration check holds."""
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt
