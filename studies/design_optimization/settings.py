"""The design study's settings: ``DesignSettings`` is the package's ``cc.design.DesignSettings``
(the NLP, its limits, the stopping rule, the starts, the build) plus what only the study chooses:
its target sets, the tip load and the corridor of the anatomy case. One frozen dataclass whose
fields each carry their rule and a docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import ctr_casadi as cc
from ctr_casadi.description.validation import count, number, one_of, optional, setting, validate_fields, vector
from ctr_casadi.design.corridor import Corridor
from ctr_casadi.design.settings import HESSIANS, MU_STRATEGIES, OBJECTIVES  # noqa: F401 (the study's CLI choices)

from . import targets as target_sets

TARGET_SETS = ("ring", "random", "corridor")


def _point(name, value):
    return vector(name, value, 3)


def _corridor(name, value):
    if not isinstance(value, Corridor):
        raise ValueError(f"{name} must be a Corridor, got {type(value).__name__}")
    return value


@dataclass(frozen=True)
class DesignSettings(cc.design.DesignSettings):
    """The package's design settings and the study's targets, load and corridor."""

    tip_force: tuple = setting((0.0, -0.02, 0.0), _point)
    """Point force [N] at the innermost tube's tip, base frame (0.02 N along -y: a 2 g weight
    with the robot inserted horizontally, y up). An NLP parameter: no rebuild when it changes."""
    target_set: str = setting("ring", one_of(*TARGET_SETS))
    """"ring", "random" or "corridor" (``targets.py``)."""
    target_count: int = setting(8, count(1, 512))
    """Number of targets K."""
    target_centre: tuple = setting((0.0, 0.0, 0.100), _point)
    """Centre [m] of the ring / the random region."""
    target_radius: float = setting(0.030, number(0.0))
    """Radius [m] of the ring / the random region around the insertion axis (in x-y)."""
    target_depth_spread: float = setting(0.010, number(0.0))
    """Ring: targets alternate between z = centre +- this [m]; random: half-height of the region."""
    target_seed: int = setting(0, count(0))
    """Seed of the random target set."""
    corridor: Corridor | None = setting(None, optional(_corridor))
    """The access corridor (None: no corridor constraint). Required by target_set "corridor"."""
    corridor_target_distance: float = setting(0.030, number(0.0))
    """"corridor" targets: distance [m] beyond the corridor exit along its tangent."""
    corridor_target_spread: float = setting(0.008, number(0.0))
    """"corridor" targets: radius [m] of their circle around that point."""
    cosserat_start: str = setting("pcs", one_of("cold", "pcs"))
    """The study verifies with Cosserat solves started from the cold PCS solve's unknowns (the
    package's default is a cold Cosserat solve)."""

    def __post_init__(self):
        validate_fields(self)
        if self.target_set == "corridor" and self.corridor is None:
            raise ValueError('corridor must be set for target_set "corridor"')

    def targets(self) -> np.ndarray:
        """(K, 3) target points [m] (``targets.py``)."""
        return target_sets.target_points(self)

    def loads(self) -> cc.Loads:
        return cc.Loads(tip_forces={0: self.tip_force})
