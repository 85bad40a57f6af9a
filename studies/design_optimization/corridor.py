"""A curved access corridor: the robot enters through a tube of given radius around a circular-arc
centreline that starts at the base plate, and works in the free space beyond its exit.

Geometry (base frame, metres). The centreline leaves the origin along +z and bends with radius
``bend_radius`` in the plane at azimuth ``plane_angle`` about z (0: towards +x) for
``length`` of arc, i.e. in the rotated frame (x', y', z), x' = cos(psi) x + sin(psi) y,

    c(phi) = (R (1 - cos phi), 0, R sin phi),   0 <= phi <= Phi = length / R.

The allowed region is the corridor (distance to the centreline circle <= the lumen radius less
the outer tube's radius) OR the half-space beyond the exit plane (the plane through c(Phi)
normal to the centreline there). Per backbone point, with rho the effective radius,

    g_tube = (dist^2 - rho^2) / rho^2,  dist^2 = (sqrt((x' - R)^2 + z^2) - R)^2 + y'^2
    g_exit = -((p' - c(Phi)) . t(Phi)) / rho          (< 0 beyond the exit)
    inside  <=>  min(g_tube, g_exit) <= 0.

The NLP uses the smooth, conservative version softmin_b(g_tube, g_exit) + log(2) / b <= 0 at
every node of the model's state output (backbone rows 1:4 of ``graph``'s ``states``), with
softmin_b(a, c) = min(a, c) - log(1 + exp(-b |a - c|)) / b (the same smooth function written
without overflow); softmin_b >= min - log(2) / b, so the smooth constraint implies the exact one.
The constraint is on the nodes only (the pieces between nodes are arcs a few mm long).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

#: Entries of ``Corridor.parameters()`` (the kernel input of the corridor constraint).
PARAMETER_NAMES = ("bend_radius", "length", "effective_radius", "plane_angle", "softness")


@dataclass(frozen=True)
class Corridor:
    """The access corridor of the anatomy case."""

    bend_radius: float = 0.100
    """Radius R [m] of the circular-arc centreline (> 0)."""
    length: float = 0.060
    """Arc length [m] of the centreline from the base plate to the exit (0 < length < pi R / 2)."""
    radius: float = 0.004
    """Lumen radius [m] of the corridor (> clearance)."""
    clearance: float = 0.00045
    """Radius [m] kept free around the backbone: the outer tube's outer radius (Table 2: 0.45 mm)."""
    plane_angle: float = 0.0
    """Azimuth psi [rad] of the bending plane about the insertion axis z (0: bends towards +x)."""
    softness: float = 40.0
    """b of the smooth minimum (dimensionless, >= 1): the smooth constraint keeps the backbone
    log(2)/b of rho^2 inside the exact wall (40: the effective radius shrinks by ~0.9 %)."""

    def __post_init__(self):
        for name in ("bend_radius", "length", "radius", "clearance", "plane_angle", "softness"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self.bend_radius <= 0:
            raise ValueError(f"bend_radius must be > 0, got {self.bend_radius!r}")
        if not 0 < self.length < math.pi * self.bend_radius / 2:
            raise ValueError(f"length must be in (0, pi bend_radius / 2), got {self.length!r}")
        if self.clearance < 0:
            raise ValueError(f"clearance must be >= 0, got {self.clearance!r}")
        if self.radius <= self.clearance:
            raise ValueError(f"radius must be > clearance ({self.clearance}), got {self.radius!r}")
        if self.softness < 1:
            raise ValueError(f"softness must be >= 1, got {self.softness!r}")

    # --- geometry ------------------------------------------------------------------------
    @property
    def effective_radius(self) -> float:
        return self.radius - self.clearance

    @property
    def exit_angle(self) -> float:
        return self.length / self.bend_radius

    def _plane(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors (bend direction e_x', binormal e_y', insertion axis e_z) in the base frame."""
        c, s = math.cos(self.plane_angle), math.sin(self.plane_angle)
        return np.array([c, s, 0.0]), np.array([-s, c, 0.0]), np.array([0.0, 0.0, 1.0])

    def centreline(self, count: int = 60, beyond: float = 0.0) -> np.ndarray:
        """(count, 3) points of the centreline from the base to the exit (plus ``beyond`` metres
        of its tangent past the exit)."""
        ex, _, ez = self._plane()
        phi = np.linspace(0.0, self.exit_angle, count)
        R = self.bend_radius
        points = np.outer(R * (1 - np.cos(phi)), ex) + np.outer(R * np.sin(phi), ez)
        if beyond > 0:
            points = np.vstack([points, self.exit_point() + beyond * self.exit_tangent()])
        return points

    def exit_point(self) -> np.ndarray:
        ex, _, ez = self._plane()
        phi, R = self.exit_angle, self.bend_radius
        return R * (1 - math.cos(phi)) * ex + R * math.sin(phi) * ez

    def exit_tangent(self) -> np.ndarray:
        ex, _, ez = self._plane()
        phi = self.exit_angle
        return math.sin(phi) * ex + math.cos(phi) * ez

    def exit_normal(self) -> np.ndarray:
        """In-plane unit normal at the exit, towards the inside of the bend."""
        ex, _, ez = self._plane()
        phi = self.exit_angle
        return math.cos(phi) * ex - math.sin(phi) * ez

    def binormal(self) -> np.ndarray:
        return self._plane()[1]

    def targets_beyond(self, count: int, distance: float, spread: float) -> np.ndarray:
        """(count, 3) targets on a circle of radius ``spread`` around the point ``distance``
        beyond the exit along the exit tangent, in the plane normal to it."""
        centre = self.exit_point() + distance * self.exit_tangent()
        phi = 2 * np.pi * np.arange(count) / count
        return centre + spread * (np.outer(np.cos(phi), self.exit_normal()) + np.outer(np.sin(phi), self.binormal()))

    # --- the constraint ------------------------------------------------------------------
    def parameters(self) -> np.ndarray:
        """The numbers the NLP's corridor constraint takes (``PARAMETER_NAMES``)."""
        return np.array([self.bend_radius, self.length, self.effective_radius, self.plane_angle, self.softness])

    def exact_values(self, points) -> np.ndarray:
        """min(g_tube, g_exit) per point ((k, 3) array): <= 0 iff the point is allowed."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        tube, exit_ = _parts(points.T, self.parameters(), np)
        return np.minimum(tube, exit_)

    def inside(self, points, tolerance: float = 0.0) -> np.ndarray:
        """Bool per point: allowed (exact region, ``tolerance`` in units of g)."""
        return self.exact_values(points) <= tolerance

    def wall_distance(self, points) -> np.ndarray:
        """Signed clearance [m] to the effective wall for points before the exit plane
        (rho - dist: > 0 inside), +inf for points beyond it."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        tube, exit_ = _parts(points.T, self.parameters(), np)
        rho = self.effective_radius
        dist = np.sqrt(np.maximum(tube * rho**2 + rho**2, 0.0))
        return np.where(exit_ <= 0, np.inf, rho - dist)


def _parts(points, parameters, lib):
    """(g_tube, g_exit) of points (3 x k) for ``lib`` = numpy or casadi."""
    R, length, rho, psi, _ = (parameters[k] for k in range(5))
    c, s = lib.cos(psi), lib.sin(psi)
    x = c * points[0, :] + s * points[1, :]
    y = -s * points[0, :] + c * points[1, :]
    z = points[2, :]
    in_plane = lib.sqrt((x - R) ** 2 + z**2)
    tube = ((in_plane - R) ** 2 + y**2 - rho**2) / rho**2
    phi = length / R
    # (p' - c(Phi)) . t(Phi) with c(Phi) = (R (1 - cos), 0, R sin), t = (sin, 0, cos)
    past = (x - R * (1 - lib.cos(phi))) * lib.sin(phi) + (z - R * lib.sin(phi)) * lib.cos(phi)
    return tube, -past / rho


def smooth_constraint(points, parameters):
    """The NLP's corridor rows (CasADi, 1 x k): softmin_b(g_tube, g_exit) + log(2)/b <= 0."""
    tube, exit_ = _parts(points, parameters, ca)
    b = parameters[4]
    gap = ca.fabs(tube - exit_)
    return ca.fmin(tube, exit_) - ca.log1p(ca.exp(-b * gap)) / b + math.log(2.0) / b
