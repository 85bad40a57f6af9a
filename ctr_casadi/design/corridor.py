"""An access corridor of the design NLP (``cc.design.optimize(..., corridor=Corridor(...))``): the
robot enters through a tube of given radius around a centreline polyline that starts at the base
plate, and (``open_exit``) works in the free space beyond its last point.

``Corridor.from_polyline(points, radius)`` takes the centreline as (P, 3) points [m] in the base
frame and the lumen radius [m] (one number, or one per vertex, linear along each segment);
``Corridor.from_csv(path)`` reads them from a CSV file with the header x,y,z[,radius] (SI);
``Corridor.arc(...)`` is the study's circular-arc corridor as a polyline (tangent polygon: exact
entry and exit directions). The constraint: every node of the model's state output (backbone rows
1:4 of ``graph``'s ``states``, all but the base) within the corridor radius less ``clearance`` of
the polyline, or beyond the exit plane. The geometry and the smooth constraint are in
``polyline.py`` (docs/design.md: why this smoothing).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import polyline

#: Consecutive centreline points closer than this [m] are refused as repeated.
MIN_SEGMENT_LENGTH = 1e-9


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _points(value, labels=None) -> tuple:
    """(P, 3) finite points with P >= 2 and no repeated consecutive point, as a tuple of tuples."""
    try:
        points = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"centerline must be a (P, 3) array of points [m], got {value!r}") from None
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"centerline must be a (P, 3) array of points [m], got shape {points.shape}")
    if len(points) < 2:
        raise ValueError(f"centerline must have at least 2 points, got {len(points)}")
    labels = labels or [f"point {j}" for j in range(len(points))]
    for j, point in enumerate(points):
        if not np.all(np.isfinite(point)):
            raise ValueError(f"centerline {labels[j]} must be finite, got {point.tolist()}")
    for j in range(len(points) - 1):
        if np.linalg.norm(points[j + 1] - points[j]) < MIN_SEGMENT_LENGTH:
            raise ValueError(f"centerline {labels[j + 1]} repeats the point before it ({points[j].tolist()}): "
                             "consecutive points must differ")
    return tuple(tuple(float(x) for x in point) for point in points)


@dataclass(frozen=True)
class Corridor:
    """An access corridor around a centreline polyline (module docstring)."""

    centerline: tuple
    """(P, 3) points [m] of the centreline, base frame, P >= 2, from the base plate (the base, the
    origin, must lie inside the corridor) to the exit; no two consecutive points equal."""
    radius: float | tuple = 0.004
    """Lumen radius [m] (> clearance): one number, or one per point (linear along each segment,
    changing by less than the segment's length)."""
    clearance: float = 0.0
    """Radius [m] kept free around the backbone, typically the outer tube's outer radius (the
    constraint is on the backbone curve: its nodes stay within radius - clearance)."""
    open_exit: bool = True
    """True: the half-space beyond the plane through the last point, normal to the last segment,
    is allowed too (the workspace the corridor leads to); False: every node inside the tube."""
    margin: float = 0.02
    """What the smooth constraint gives up, as a fraction of the effective radius squared (0 <
    margin < 0.5): nodes stay within rho sqrt(1 - margin) (0.02: 1 % of rho); the log-sum-exp
    sharpness is b = log(terms) / margin (``polyline.py``)."""
    name: str = field(default="", compare=False)
    """Free text (e.g. "arc R 100 mm, 60 mm"), for reports."""

    def __post_init__(self):
        object.__setattr__(self, "centerline", _points(self.centerline))
        count = len(self.centerline)
        if isinstance(self.radius, (list, tuple, np.ndarray)):
            radii = tuple(_number(f"radius[{j}]", r) for j, r in enumerate(self.radius))
            if len(radii) != count:
                raise ValueError(f"radius must be one number or one per centerline point ({count}), got {len(radii)}")
            object.__setattr__(self, "radius", radii)
        else:
            object.__setattr__(self, "radius", _number("radius", self.radius))
        clearance = _number("clearance", self.clearance)
        if clearance < 0:
            raise ValueError(f"clearance must be >= 0, got {clearance!r}")
        for j, r in enumerate(self.radii()):
            if r <= clearance:
                raise ValueError(f"radius must be > 0 and > clearance ({clearance}) at every point, got {r!r} at point {j}")
        if not isinstance(self.open_exit, bool):
            raise ValueError(f"open_exit must be true or false, got {self.open_exit!r}")
        if not 0 < _number("margin", self.margin) < 0.5:
            raise ValueError(f"margin must be in (0, 0.5), got {self.margin!r}")
        rho, points = self.effective_radii(), self.points
        for i in range(count - 1):
            if abs(rho[i + 1] - rho[i]) >= np.linalg.norm(points[i + 1] - points[i]):
                raise ValueError(f"radius must change by less than the segment length between points {i} and {i + 1}")
        if not self.inside(np.zeros((1, 3)))[0]:
            raise ValueError("centerline must start at the base plate: the base (the origin) is outside the corridor "
                             f"(first point {list(self.centerline[0])}, radius {self.radii()[0]})")

    # --- construction --------------------------------------------------------------------
    @classmethod
    def from_polyline(cls, points, radius, **options) -> "Corridor":
        """The corridor of (P, 3) centreline points [m] and a radius [m] (one, or one per point);
        ``options``: clearance, open_exit, margin, name."""
        return cls(centerline=points, radius=radius, **options)

    @classmethod
    def from_csv(cls, path, radius=None, **options) -> "Corridor":
        """The corridor of a CSV file with the header x,y,z[,radius] (SI, one row per point); a
        radius column and ``radius`` exclude each other."""
        points, radii, labels = read_csv(path)
        if radii is not None and radius is not None:
            raise ValueError(f"radius: {str(path)!r} has a radius column; do not give radius as well")
        if radii is None and radius is None:
            raise ValueError(f"radius is required: {str(path)!r} has no radius column")
        _points(points, labels)  # errors naming the file's lines
        return cls(centerline=points, radius=radii if radii is not None else radius, **options)

    @classmethod
    def arc(cls, bend_radius: float = 0.100, length: float = 0.060, radius: float = 0.004,
            clearance: float = 0.00045, plane_angle: float = 0.0, segments: int = 24, **options) -> "Corridor":
        """The study's corridor: a circular arc of ``bend_radius`` [m] and ``length`` [m] leaving
        the origin along +z and bending towards azimuth ``plane_angle`` [rad] (0: +x), as its
        tangent polygon with ``segments`` + 1 tangent points (entry and exit exact; the polygon is
        at most bend_radius (sec(phi / 2 segments) - 1) outside the arc)."""
        bend_radius, length = _number("bend_radius", bend_radius), _number("length", length)
        if bend_radius <= 0:
            raise ValueError(f"bend_radius must be > 0, got {bend_radius!r}")
        if not 0 < length < math.pi * bend_radius / 2:
            raise ValueError(f"length must be in (0, pi bend_radius / 2), got {length!r}")
        if isinstance(segments, bool) or not isinstance(segments, int) or segments < 1:
            raise ValueError(f"segments must be an integer >= 1, got {segments!r}")
        psi, R, phi = _number("plane_angle", plane_angle), bend_radius, length / bend_radius
        tangent_at = np.linspace(0.0, phi, segments + 1)
        middle = (tangent_at[:-1] + tangent_at[1:]) / 2  # consecutive tangents meet at the mid angle
        reach = R / np.cos((tangent_at[1] - tangent_at[0]) / 2)
        x = np.concatenate([[0.0], R - reach * np.cos(middle), [R * (1 - math.cos(phi))]])
        z = np.concatenate([[0.0], reach * np.sin(middle), [R * math.sin(phi)]])
        points = np.column_stack([math.cos(psi) * x, math.sin(psi) * x, z])
        name = options.pop("name", f"arc R {1e3 * R:g} mm, {1e3 * length:g} mm, lumen {1e3 * radius:g} mm")
        return cls(centerline=points, radius=radius, clearance=clearance, name=name, **options)

    # --- geometry ------------------------------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        """(P, 3) centreline points [m]."""
        return np.array(self.centerline)

    def radii(self) -> np.ndarray:
        """(P,) lumen radius [m] at every point."""
        r = self.radius
        return np.array(r, dtype=float) if isinstance(r, tuple) else np.full(len(self.centerline), r)

    def effective_radii(self) -> np.ndarray:
        """(P,) radius less the clearance [m]: what the backbone nodes must keep to."""
        return self.radii() - self.clearance

    def exit_point(self) -> np.ndarray:
        return self.points[-1].copy()

    def exit_tangent(self) -> np.ndarray:
        e = self.points[-1] - self.points[-2]
        return e / np.linalg.norm(e)

    def exit_normal(self) -> np.ndarray:
        """Unit normal at the exit towards the inside of the last bend (any normal if straight)."""
        t = self.exit_tangent()
        if len(self.centerline) > 2:
            before = self.points[-2] - self.points[-3]
            inward = -(before - (before @ t) * t)
            if np.linalg.norm(inward) > 1e-12 * np.linalg.norm(before):
                return inward / np.linalg.norm(inward)
        axis = np.eye(3)[int(np.argmin(np.abs(t)))]
        normal = axis - (axis @ t) * t
        return normal / np.linalg.norm(normal)

    def binormal(self) -> np.ndarray:
        """exit_tangent x exit_normal."""
        return np.cross(self.exit_tangent(), self.exit_normal())

    def targets_beyond(self, count: int, distance: float, spread: float) -> np.ndarray:
        """(count, 3) targets on a circle of radius ``spread`` around the point ``distance``
        beyond the exit along the exit tangent, in the plane normal to it."""
        centre = self.exit_point() + distance * self.exit_tangent()
        phi = 2 * np.pi * np.arange(count) / count
        return centre + spread * (np.outer(np.cos(phi), self.exit_normal()) + np.outer(np.sin(phi), self.binormal()))

    # --- the constraint ------------------------------------------------------------------
    def parameters(self) -> np.ndarray:
        """The numbers the NLP's corridor rows take (``polyline.pack``)."""
        return polyline.pack(self.points, self.effective_radii(), self.margin)

    def exact_values(self, points) -> np.ndarray:
        """min_j g_j per point ((k, 3) array): <= 0 iff the point is allowed (``polyline.py``)."""
        return np.min(polyline.exact_terms(points, self.points, self.effective_radii(), self.open_exit), axis=0)

    def inside(self, points, tolerance: float = 0.0) -> np.ndarray:
        """Bool per point: allowed (exact region, ``tolerance`` in units of g)."""
        return self.exact_values(points) <= tolerance

    def wall_distance(self, points) -> np.ndarray:
        """Signed clearance [m] to the effective wall (> 0 inside; ``polyline.clearance``), +inf
        for points beyond the exit plane of an open exit."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        distance = polyline.clearance(points, self.points, self.effective_radii())
        if not self.open_exit:
            return distance
        beyond = (points - self.exit_point()) @ self.exit_tangent() > 0
        return np.where(beyond, np.inf, distance)


def read_csv(path) -> tuple[np.ndarray, np.ndarray | None, list]:
    """(points (P, 3), radii (P,) or None, a label per point naming its line) of a corridor CSV."""
    path = Path(path)
    try:
        with open(path, newline="") as handle:
            rows = [(n, row) for n, row in enumerate(csv.reader(handle), start=1) if any(c.strip() for c in row)]
    except OSError as error:
        raise ValueError(f"corridor file {str(path)!r}: cannot read it ({error.strerror})") from None
    header = [c.strip() for c in rows[0][1]] if rows else []
    if header not in (["x", "y", "z"], ["x", "y", "z", "radius"]):
        raise ValueError(f"corridor file {str(path)!r} line 1: the header must be x,y,z or x,y,z,radius (metres), "
                         f"got {','.join(header)!r}")
    values, labels = [], []
    for line, row in rows[1:]:
        where = f"corridor file {str(path)!r} line {line}"
        if len(row) != len(header):
            raise ValueError(f"{where}: expected {len(header)} numbers ({','.join(header)}), got {len(row)}")
        try:
            numbers = [float(c) for c in row]
        except ValueError:
            raise ValueError(f"{where}: not a number in {','.join(row)!r}") from None
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError(f"{where}: values must be finite, got {','.join(row)!r}")
        values.append(numbers)
        labels.append(f"({where})")
    if len(values) < 2:
        raise ValueError(f"corridor file {str(path)!r}: centerline must have at least 2 points, got {len(values)}")
    array = np.array(values)
    return array[:, :3], (array[:, 3] if len(header) == 4 else None), labels
