"""Named layouts of the vectors every model graph exchanges: the design vector ``p``, the load
vector ``w`` and the state matrix. Every model, the code generation, the Jacobians and the tests
read entries through these names, never through literal offsets.

    p = [tube 0: ID, OD, Ls, Lc, kappa, E, G, rho | tube 1: ... ]                (8 per tube)
    w = [tip forces (3 n) | tip moment (3) | point-force slots (4 k: s, fx, fy, fz) |
         distributed force per length (3) | gravitational acceleration (3)]
    state column = [s, p (3), R_B (9, column-major), m (3), theta (n), tau (n)]

One graph serves every load case: a model is built with ``k`` point-force slots, and an unused
slot is a zero force at s = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from ..description.loads import Loads
from ..description.robot import TUBE_PARAMETERS


# --- design vector p ---------------------------------------------------------------------
@dataclass(frozen=True)
class SymbolicTubes:
    """Per-tube quantities unpacked from a design vector (lists over tubes; SX, MX or floats)."""

    inner_diameter: list
    outer_diameter: list
    straight_length: list
    curved_length: list
    precurvature: list
    youngs_modulus: list
    shear_modulus: list
    density: list

    @property
    def n_tubes(self) -> int:
        return len(self.outer_diameter)

    @property
    def second_moment(self) -> list:
        return [ca.pi * (od**4 - idi**4) / 64 for od, idi in zip(self.outer_diameter, self.inner_diameter)]

    @property
    def bending_stiffness(self) -> list:
        return [e * i for e, i in zip(self.youngs_modulus, self.second_moment)]

    @property
    def torsional_stiffness(self) -> list:
        return [g * 2 * i for g, i in zip(self.shear_modulus, self.second_moment)]

    @property
    def mass_per_length(self) -> list:
        return [
            rho * ca.pi * (od**2 - idi**2) / 4
            for rho, od, idi in zip(self.density, self.outer_diameter, self.inner_diameter)
        ]

    @property
    def length(self) -> list:
        return [ls + lc for ls, lc in zip(self.straight_length, self.curved_length)]


@dataclass(frozen=True)
class DesignVector:
    """Layout of the design vector ``p``: ``TUBE_PARAMETERS`` of each tube, innermost first."""

    n_tubes: int

    @property
    def width(self) -> int:
        """Parameters per tube."""
        return len(TUBE_PARAMETERS)

    @property
    def size(self) -> int:
        return self.width * self.n_tubes

    def index(self, tube: int, parameter: str) -> int:
        """Position of ``parameter`` (a ``TUBE_PARAMETERS`` name) of ``tube`` in p."""
        return self.width * tube + TUBE_PARAMETERS.index(parameter)

    def split(self, p) -> SymbolicTubes:
        """The tubes' parameters as lists (symbolic or numeric)."""
        return SymbolicTubes(**{
            name: [p[self.index(i, name)] for i in range(self.n_tubes)] for name in TUBE_PARAMETERS
        })


# --- load vector w -----------------------------------------------------------------------
class LoadParts(NamedTuple):
    """The load vector split into its parts (symbolic)."""

    tip_forces: object
    """3 x n: force at each tube's tip."""
    tip_moment: object
    """3: moment at the robot tip."""
    point_s: object
    """k: arc length of each point-force slot."""
    point_forces: object
    """3 x k: force of each slot."""
    distributed: object
    """3: force per length."""
    gravity: object
    """3: gravitational acceleration."""


@dataclass(frozen=True)
class LoadVector:
    """Layout of the load vector ``w`` (module docstring)."""

    n_tubes: int
    point_force_slots: int

    @property
    def size(self) -> int:
        return 3 * self.n_tubes + 3 + 4 * self.point_force_slots + 3 + 3

    def tip_force(self, tube: int) -> slice:
        return slice(3 * tube, 3 * tube + 3)

    @property
    def tip_forces(self) -> slice:
        return slice(0, 3 * self.n_tubes)

    @property
    def tip_moment(self) -> slice:
        start = 3 * self.n_tubes
        return slice(start, start + 3)

    @property
    def slots(self) -> slice:
        start = self.tip_moment.stop
        return slice(start, start + 4 * self.point_force_slots)

    def slot_position(self, slot: int) -> int:
        """Index of the arc length s of point-force slot ``slot``."""
        return self.slots.start + 4 * slot

    def slot_force(self, slot: int) -> slice:
        start = self.slot_position(slot) + 1
        return slice(start, start + 3)

    @property
    def distributed(self) -> slice:
        start = self.slots.stop
        return slice(start, start + 3)

    @property
    def gravity(self) -> slice:
        start = self.distributed.stop
        return slice(start, start + 3)

    def force_mask(self) -> np.ndarray:
        """1 on every force, moment and acceleration entry, 0 on the slot positions s: ``w * (1 -
        mask + lam * mask)`` scales the loads by lam and keeps where the point forces act."""
        mask = np.ones(self.size)
        for slot in range(self.point_force_slots):
            mask[self.slot_position(slot)] = 0.0
        return mask

    def wrench_selection(self) -> np.ndarray:
        """(size x 6) matrix placing (force on tube 0's tip, tip moment) into w."""
        selection = np.zeros((self.size, 6))
        for k in range(3):
            selection[self.tip_force(0).start + k, k] = 1.0
            selection[self.tip_moment.start + k, 3 + k] = 1.0
        return selection

    def encode(self, loads: Loads) -> np.ndarray:
        """The numeric load vector of ``loads``."""
        if len(loads.point_forces) > self.point_force_slots:
            raise ValueError(
                f"point_forces has {len(loads.point_forces)} entries, but the model was built with "
                f"point_force_slots={self.point_force_slots}"
            )
        w = np.zeros(self.size)
        for tube, force in loads.tip_forces.items():
            if not 0 <= tube < self.n_tubes:
                raise ValueError(f"tip_forces names tube {tube}, but the robot has tubes 0..{self.n_tubes - 1}")
            w[self.tip_force(tube)] = force
        if loads.tip_moment is not None:
            w[self.tip_moment] = loads.tip_moment
        for slot, (s, force) in enumerate(loads.point_forces):
            w[self.slot_position(slot)] = s
            w[self.slot_force(slot)] = force
        if loads.distributed_force is not None:
            w[self.distributed] = loads.distributed_force
        if loads.gravity is not None:
            w[self.gravity] = loads.gravity
        return w

    def split(self, w) -> LoadParts:
        """The parts of a symbolic (or numeric DM) load vector."""
        n, k = self.n_tubes, self.point_force_slots
        slots = ca.reshape(w[self.slots], 4, k) if k else None
        return LoadParts(
            tip_forces=ca.reshape(w[self.tip_forces], 3, n),
            tip_moment=w[self.tip_moment],
            point_s=slots[0, :].T if k else type(w)(0, 1),
            point_forces=slots[1:4, :] if k else type(w)(3, 0),
            distributed=w[self.distributed],
            gravity=w[self.gravity],
        )


# --- state matrix ------------------------------------------------------------------------
@dataclass(frozen=True)
class StateMatrix:
    """Layout of a state column (module docstring); the graph's ``states`` output is one column
    per backbone node, s = 0 first."""

    n_tubes: int

    arc_length = slice(0, 1)
    position = slice(1, 4)
    frame = slice(4, 13)
    """R_B, column-major (3 x 3 = ``reshape(column[frame], 3, 3)``)."""
    moment = slice(13, 16)

    @property
    def twist_angle(self) -> slice:
        return slice(16, 16 + self.n_tubes)

    @property
    def torsion(self) -> slice:
        return slice(16 + self.n_tubes, 16 + 2 * self.n_tubes)

    @property
    def size(self) -> int:
        return 16 + 2 * self.n_tubes

    ROWS = ("arc_length", "position", "frame", "moment", "twist_angle", "torsion")

    def column(self, arc_length, position, frame, moment, twist_angle, torsion):
        """One state column from its parts (``frame`` a 3 x 3 matrix)."""
        return ca.vertcat(arc_length, position, ca.reshape(frame, 9, 1), moment, twist_angle, torsion)

    def rotation(self, column):
        """R_B of one state column as a 3 x 3 matrix."""
        return ca.reshape(column[self.frame], 3, 3)

    def unpack(self, states) -> dict:
        """The rows of a state matrix (symbolic or numeric), by name."""
        return {name: states[getattr(self, name), :] for name in self.ROWS}
