"""External loads on the robot, and their encoding as the numeric load vector ``w`` of a model.

All vectors are in the base frame (conventions.md). The load vector that every model graph takes
is laid out as

    w = [tip forces (3 n) | tip moment (3) | point-force slots (4 k: s, fx, fy, fz) |
         distributed force per length (3) | gravitational acceleration (3)]

so that one graph serves every load case: a model is built with ``k`` point-force slots and an
unused slot is a zero force at s = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .robot import Actuation, Robot, _finite, _vector

#: Gravitational acceleration used by ``Loads.with_gravity()`` and the CLI's ``--gravity``:
#: 9.81 m/s^2 along -y of the base frame (robot inserted horizontally, y pointing up).
DEFAULT_GRAVITY = (0.0, -9.81, 0.0)


@dataclass(frozen=True)
class Loads:
    """External loads. Every field is optional; ``Loads()`` is the unloaded robot."""

    tip_forces: Mapping[int, tuple[float, float, float]] | None = None
    """Point force [N] at the tip of tube ``index`` (0 = innermost), {index: (fx, fy, fz)}."""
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
            tips[int(key)] = _vector(f"tip_forces[{key}]", force, 3)
        object.__setattr__(self, "tip_forces", tips)
        if self.tip_moment is not None:
            object.__setattr__(self, "tip_moment", _vector("tip_moment", self.tip_moment, 3))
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
            points.append((_finite(f"point_forces[{k}].s", s), _vector(f"point_forces[{k}].force", force, 3)))
        object.__setattr__(self, "point_forces", tuple(points))
        for name in ("distributed_force", "gravity"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _vector(name, getattr(self, name), 3))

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
                    f"point_forces[{k}] is at s = {s} m, outside the exposed robot [0, {exposed}] m"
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

    def encode(self, n_tubes: int, point_force_slots: int) -> np.ndarray:
        """The load vector ``w`` (module docstring) for a model with the given sizes."""
        if len(self.point_forces) > point_force_slots:
            raise ValueError(
                f"point_forces has {len(self.point_forces)} entries, but the model was built with "
                f"point_force_slots={point_force_slots}"
            )
        w = np.zeros(load_vector_size(n_tubes, point_force_slots))
        for index, force in self.tip_forces.items():
            if not 0 <= index < n_tubes:
                raise ValueError(
                    f"tip_forces names tube {index}, but the robot has tubes 0..{n_tubes - 1}"
                )
            w[3 * index : 3 * index + 3] = force
        offset = 3 * n_tubes
        if self.tip_moment is not None:
            w[offset : offset + 3] = self.tip_moment
        offset += 3
        for k, (s, force) in enumerate(self.point_forces):
            w[offset + 4 * k] = s
            w[offset + 4 * k + 1 : offset + 4 * k + 4] = force
        offset += 4 * point_force_slots
        if self.distributed_force is not None:
            w[offset : offset + 3] = self.distributed_force
        if self.gravity is not None:
            w[offset + 3 : offset + 6] = self.gravity
        return w


def load_vector_size(n_tubes: int, point_force_slots: int) -> int:
    """Length of the load vector ``w`` for ``n_tubes`` tubes and ``point_force_slots`` slots."""
    return 3 * n_tubes + 3 + 4 * point_force_slots + 3 + 3


@dataclass(frozen=True)
class LoadVectorLayout:
    """Where each load sits in the symbolic load vector ``w`` (used by the model graphs)."""

    n_tubes: int
    point_force_slots: int

    def split(self, w):
        """(tip_forces 3xn, tip_moment 3, point_s k, point_forces 3xk, distributed 3, gravity 3)."""
        import casadi as ca

        n, k = self.n_tubes, self.point_force_slots
        tip_forces = ca.reshape(w[0 : 3 * n], 3, n)
        offset = 3 * n
        tip_moment = w[offset : offset + 3]
        offset += 3
        slots = ca.reshape(w[offset : offset + 4 * k], 4, k) if k else None
        point_s = slots[0, :].T if k else type(w)(0, 1)
        point_f = slots[1:4, :] if k else type(w)(3, 0)
        offset += 4 * k
        distributed = w[offset : offset + 3]
        gravity = w[offset + 3 : offset + 6]
        return tip_forces, tip_moment, point_s, point_f, distributed, gravity
