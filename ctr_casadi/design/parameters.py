"""The free design parameters of a design problem: which tube fields the NLP may change, their
units and bounds, the linear map from the NLP's design variables d to the model's design vector
p(d), the design-only constraint rows (strain with a free diameter, wall thickness, nesting),
and the robot of a design.

Names (``FREE_PARAMETERS``) are the ``Tube`` fields; "precurvature" frees that field of every
tube, "precurvature[1]" only of tube 1 (innermost = 0). Units of d (``UNITS``): 1/m for the
precurvature, mm for the lengths and diameters (O(1) numbers for IPOPT). When a curved length is
free and the straight length of that tube is not, the tube keeps its total length
(Ls_i = L_i - Lc_i: the actuation unit's stroke is unchanged); free both to change L_i.

Bounds are SI ((low, high) per name or per "name[i]"); defaults: precurvature [0, 2 strain_limit /
OD_i], curved length [min_curved_length, L_i - min_straight_length] (total length kept) or
[min_curved_length, inf), straight length [min_straight_length, inf); a free diameter has no
default range and must be bounded by the caller.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import replace

import casadi as ca
import numpy as np

from ..description.robot import Robot, Tube
from ..layout.vectors import DesignVector

FREE_PARAMETERS = ("precurvature", "curved_length", "straight_length", "inner_diameter", "outer_diameter")
UNITS = {"precurvature": 1.0, "curved_length": 1e-3, "straight_length": 1e-3, "inner_diameter": 1e-3,
         "outer_diameter": 1e-3}
"""SI value of one unit of the design variable: d_j = p_j / UNITS[name]."""
UNIT_NAMES = {"precurvature": "1/m", "curved_length": "mm", "straight_length": "mm", "inner_diameter": "mm",
              "outer_diameter": "mm"}
LENGTHS = ("curved_length", "straight_length")
DIAMETERS = ("inner_diameter", "outer_diameter")
_ENTRY = re.compile(r"^([a-z_]+)(?:\[(\d+)\])?$")


def suggestion(word: str, options) -> str:
    """'; did you mean X?' for the closest of ``options``, or ''."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def parse_entry(field: str, entry, n_tubes: int) -> tuple[str, list[int]]:
    """("name", tubes) of one free-parameter entry "name" or "name[i]" (ValueError naming ``field``)."""
    match = _ENTRY.match(entry) if isinstance(entry, str) else None
    if match is None:
        raise ValueError(f"{field} entries must be a tube field name or 'name[i]', got {entry!r}")
    name, index = match.group(1), match.group(2)
    if name not in FREE_PARAMETERS:
        raise ValueError(f"{field}: {name!r} is not a free design parameter (one of {', '.join(FREE_PARAMETERS)})"
                         + suggestion(name, FREE_PARAMETERS))
    if index is None:
        return name, list(range(n_tubes))
    if int(index) >= n_tubes:
        raise ValueError(f"{field}: {entry!r} names tube {index}, the robot has {n_tubes} tubes (0..{n_tubes - 1})")
    return name, [int(index)]


class DesignSpace:
    """The free parameters of ``robot`` and their map d -> p (module docstring)."""

    def __init__(self, robot: Robot, free, settings, bounds=None):
        if not isinstance(robot, Robot):
            raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
        if isinstance(free, str) or not free:
            raise ValueError(f"free must be a non-empty sequence of parameter names, got {free!r}")
        self.robot, self.settings, self.n_tubes = robot, settings, robot.n_tubes
        self.layout = DesignVector(self.n_tubes)
        self.variables: list[tuple[str, int]] = []
        for entry in free:
            name, tubes = parse_entry("free", entry, self.n_tubes)
            for i in tubes:
                if (name, i) in self.variables:
                    raise ValueError(f"free names {name}[{i}] twice")
                self.variables.append((name, i))
        self.free = set(self.variables)
        self.lengths_free = any(name in LENGTHS for name, _ in self.variables)
        self.p_fixed, self.selection = self._map()
        self.start = self.design_of(robot)
        self.lower, self.upper = self._bounds(dict(bounds or {}))
        if np.any(self.start < self.lower) or np.any(self.start > self.upper):
            bad = [self.label(j) for j in range(self.size) if not self.lower[j] <= self.start[j] <= self.upper[j]]
            raise ValueError(f"bounds: the robot's design lies outside the bounds of {', '.join(bad)}")

    @property
    def size(self) -> int:
        return len(self.variables)

    def label(self, j: int) -> str:
        name, i = self.variables[j]
        return f"{name}[{i}]"

    def unit_name(self, j: int) -> str:
        return UNIT_NAMES[self.variables[j][0]]

    def _map(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_fixed, selection): p(d) = p_fixed + selection d."""
        p_fixed = self.robot.design_vector().astype(float).copy()
        selection = np.zeros((p_fixed.size, self.size))
        for j, (name, i) in enumerate(self.variables):
            index = self.layout.index(i, name)
            p_fixed[index] = 0.0
            selection[index, j] = UNITS[name]
            if name == "curved_length" and ("straight_length", i) not in self.free:
                straight = self.layout.index(i, "straight_length")
                p_fixed[straight] = self.robot.tubes[i].length
                selection[straight, j] = -UNITS[name]
        return p_fixed, selection

    def design_vector(self, design) -> np.ndarray:
        return self.p_fixed + self.selection @ np.asarray(design, dtype=float).ravel()

    def design_of(self, robot: Robot) -> np.ndarray:
        """d of a robot with this problem's tube count."""
        p = robot.design_vector()
        return np.array([p[self.layout.index(i, name)] / UNITS[name] for name, i in self.variables])

    def robot_of(self, design) -> Robot:
        """The robot of design d: the start robot with the free fields replaced (names kept)."""
        p = self.design_vector(design)
        width = self.layout.width
        tubes = tuple(replace(Tube(*p[k * width : (k + 1) * width]), name=tube.name)
                      for k, tube in enumerate(self.robot.tubes))
        return Robot(tubes, name=self.robot.name, notes=self.robot.notes, calibration=self.robot.calibration)

    def reference_scale(self) -> np.ndarray:
        """max(|d_start|, 1 unit): the scale of the regularization and of ``scale_design``."""
        return np.maximum(np.abs(self.start), 1.0)

    # --- bounds --------------------------------------------------------------------------
    def _default_bounds(self, name: str, i: int) -> tuple[float, float]:
        s, tube = self.settings, self.robot.tubes[i]
        if name == "precurvature":
            diameter = tube.outer_diameter
            if ("outer_diameter", i) in self.free:
                return 0.0, math.inf  # the strain row bounds it
            return 0.0, 2 * s.strain_limit / diameter
        if name == "curved_length":
            keep_total = ("straight_length", i) not in self.free
            return s.min_curved_length, (tube.length - s.min_straight_length) if keep_total else math.inf
        if name == "straight_length":
            return s.min_straight_length, math.inf
        raise ValueError(f"bounds must give {name}[{i}] (or {name}): a free diameter has no default range")

    def _bounds(self, given: dict) -> tuple[np.ndarray, np.ndarray]:
        per_entry = {}
        for key, value in given.items():
            name, tubes = parse_entry("bounds", key, self.n_tubes)
            try:
                low, high = (float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f"bounds[{key!r}] must be (low, high) in SI units, got {value!r}") from None
            if math.isnan(low) or math.isnan(high) or low > high:
                raise ValueError(f"bounds[{key!r}] must have low <= high, got {value!r}")
            for i in tubes:
                if (name, i) not in self.free:
                    raise ValueError(f"bounds[{key!r}]: {name}[{i}] is not free")
                if "[" in key or (name, i) not in per_entry:
                    per_entry[(name, i)] = (low, high)
        lower, upper = [], []
        for name, i in self.variables:
            low, high = per_entry.get((name, i)) or self._default_bounds(name, i)
            lower.append(low / UNITS[name])
            upper.append(high / UNITS[name])
        return np.array(lower), np.array(upper)

    # --- design rows ---------------------------------------------------------------------
    def rows(self, d) -> tuple[object, list[str]]:
        """(rows, names) of the design-only constraints, each row >= 0, for symbolic or numeric
        d: strain_limit - kappa_i OD_i / 2 (percent) where OD_i is free; (OD_i - ID_i) / 2 -
        min_wall and ID_{i+1} - OD_i - min_gap (mm) where a diameter they hold is free."""
        s = self.settings
        p = ca.DM(self.p_fixed) + ca.DM(self.selection) @ d
        parts = self.layout.split(p)
        rows, names = [], []
        for i in range(self.n_tubes):
            if ("outer_diameter", i) in self.free:
                rows.append(100 * (s.strain_limit - parts.precurvature[i] * parts.outer_diameter[i] / 2))
                names.append(f"strain[{i}]")
            if ("outer_diameter", i) in self.free or ("inner_diameter", i) in self.free:
                rows.append(1e3 * ((parts.outer_diameter[i] - parts.inner_diameter[i]) / 2 - s.min_wall))
                names.append(f"wall[{i}]")
            if i + 1 < self.n_tubes and (("outer_diameter", i) in self.free or ("inner_diameter", i + 1) in self.free):
                rows.append(1e3 * (parts.inner_diameter[i + 1] - parts.outer_diameter[i] - s.min_gap))
                names.append(f"nesting[{i}]")
        return (ca.vertcat(*rows) if rows else ca.MX(0, 1) if isinstance(d, ca.MX) else ca.DM(0, 1)), names
