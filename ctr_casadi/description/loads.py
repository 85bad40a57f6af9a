"""External loads on the robot: tip forces, a tip moment, point forces along the backbone, a
distributed force and gravity. All vectors are in the base frame (docs/conventions.md). How a
model receives them as its numeric load vector ``w`` is ``ctr_casadi.layout.LoadVector``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .robot import Actuation, Robot
from .validation import real, vector

#: Gravitational acceleration used by ``Loads.with_gravity()`` and the CLI's ``--gravity``:
#: 9.81 m/s^2 along -y of the base frame (robot inserted horizontally, y pointing up).
DEFAULT_GRAVITY = (0.0, -9.81, 0.0)


class TipForces(dict):
    """The validated {tube index: (fx, fy, fz)} of a ``Loads``, read-only like the rest of it.

    Why: a ``Loads`` is checked once, and its load vector is cached per object by the compiled
    warm solve; a force changed in place would skip the checks and be silently ignored by the
    cache. A dict subclass, so it compares, prints, iterates and serializes as a dict."""

    def _read_only(self, *args, **kwargs):
        raise TypeError("Loads.tip_forces is read-only: make a new Loads, e.g. "
                        "dataclasses.replace(loads, tip_forces={...})")

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = __ior__ = _read_only

    def __reduce__(self):
        return TipForces, (dict(self),)

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class Loads:
    """External loads. Every field is optional; ``Loads()`` is the unloaded robot."""

    tip_forces: Mapping[int, tuple[float, float, float]] | None = None
    """Point force [N] at the tip of tube ``index`` (0 = innermost), {index: (fx, fy, fz)};
    read-only once constructed (``TipForces``)."""
    tip_moment: tuple[float, float, float] | None = None
    """Point moment [N m] at the robot tip (the innermost tube's tip)."""
    point_forces: Sequence[tuple[float, tuple[float, float, float]]] = ()
    """Point forces [N] at given arc lengths s [m] of the exposed robot: [(s, (fx, fy, fz)), ...]."""
    distributed_force: tuple[float, float, float] | None = None
    """Force per unit length [N/m], uniform over the exposed robot 0 <= s <= l_1."""
    gravity: tuple[float, float, float] | None = None
    """Gravitational acceleration [m/s^2] acting on the tubes' own weight (rho A g per length)."""

    def __post_init__(self):
        tips = {}
        if self.tip_forces is not None and not isinstance(self.tip_forces, Mapping):
            raise ValueError(f"tip_forces must be a mapping {{tube_index: (fx, fy, fz)}}, got {self.tip_forces!r}")
        for key, force in dict(self.tip_forces or {}).items():
            if isinstance(key, bool) or not isinstance(key, (int, np.integer)):
                raise ValueError(f"tip_forces keys must be tube indices (int), got {key!r}")
            tips[int(key)] = vector(f"tip_forces[{key}]", force, 3)
        object.__setattr__(self, "tip_forces", TipForces(tips))
        if self.tip_moment is not None:
            object.__setattr__(self, "tip_moment", vector("tip_moment", self.tip_moment, 3))
        points = []
        try:
            point_items = list(self.point_forces or ())
        except TypeError:
            raise ValueError(f"point_forces must be a sequence of (s, (fx, fy, fz)), got {self.point_forces!r}") from None
        for k, item in enumerate(point_items):
            try:
                s, force = item
            except (TypeError, ValueError):
                raise ValueError(f"point_forces[{k}] must be (s, (fx, fy, fz)), got {item!r}") from None
            points.append((real(f"point_forces[{k}].s", s), vector(f"point_forces[{k}].force", force, 3)))
        object.__setattr__(self, "point_forces", tuple(points))
        for name in ("distributed_force", "gravity"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, vector(name, getattr(self, name), 3))

    def validate_for(self, robot: Robot, actuation: Actuation) -> None:
        """Raise ``ValueError`` unless these loads can act on ``robot`` in ``actuation``."""
        for index in self.tip_forces:
            if not 0 <= index < robot.n_tubes:
                raise ValueError(
                    f"tip_forces names tube {index}, but the robot has tubes 0..{robot.n_tubes - 1}"
                )
        exposed = float(actuation.tip_arc_lengths(robot)[0])
        for k, (s, _) in enumerate(self.point_forces):
            if not 0.0 <= s <= exposed:
                raise ValueError(
                    f"point_forces[{k}] is at s = {s:.6g} m, outside the exposed robot [0, {exposed:.6g}] m"
                )

    def scaled(self, factor: float) -> "Loads":
        """Every force, moment and acceleration multiplied by ``factor`` (point-force locations kept)."""
        mul = lambda v: None if v is None else tuple(factor * np.asarray(v))
        return Loads(
            tip_forces={i: mul(f) for i, f in self.tip_forces.items()},
            tip_moment=mul(self.tip_moment),
            point_forces=[(s, mul(f)) for s, f in self.point_forces],
            distributed_force=mul(self.distributed_force),
            gravity=mul(self.gravity),
        )

    def with_gravity(self, gravity=DEFAULT_GRAVITY) -> "Loads":
        return Loads(self.tip_forces, self.tip_moment, self.point_forces, self.distributed_force, gravity)
