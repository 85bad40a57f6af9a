"""The paper's robots and load cases, converted to SI (the paper's tables are in mm and GPa)."""

from __future__ import annotations

import math

from .loads import Loads
from .robot import Actuation, Robot, Tube

_MM = 1e-3
_GPA = 1e9


def _tube(inner_mm, outer_mm, straight_mm, curved_mm, kappa, e_gpa, g_gpa) -> Tube:
    return Tube(
        inner_diameter=inner_mm * _MM,
        outer_diameter=outer_mm * _MM,
        straight_length=straight_mm * _MM,
        curved_length=curved_mm * _MM,
        precurvature=kappa,
        youngs_modulus=e_gpa * _GPA,
        shear_modulus=g_gpa * _GPA,
    )


def table2() -> Robot:
    """The three-tube simulation robot of the paper's Table 2."""
    return Robot(
        (
            _tube(0.385, 0.515, 165, 100, 6.46, 70, 26.31),
            _tube(0.55, 0.76, 105, 50, 6.2, 70, 26.31),
            _tube(0.8, 0.9, 85, 50, 5.0, 70, 26.31),
        )
    )


def table5() -> Robot:
    """The two-tube experimental robot of the paper's Table 5."""
    return Robot(
        (
            _tube(0.385, 0.515, 165, 125, 6.46, 70, 26.3),
            _tube(0.55, 0.76, 105, 65, 6.2, 70, 26.3),
        )
    )


def table3_loads() -> Loads:
    """The paper's Table 3 point forces at the tips of tubes 1, 2 and 3 [N]."""
    return Loads(tip_forces={0: (0.0, 0.0, -0.1), 1: (0.0, 0.1, 0.0), 2: (-0.2, 0.0, 0.0)})


def demo_actuation() -> Actuation:
    """The actuation of the README demo: alpha = (0, pi/2, pi), beta = (0.12, 0.07, 0.06) m."""
    return Actuation(alpha=(0.0, math.pi / 2, math.pi), beta=(0.12, 0.07, 0.06))


# --- the paper's Table 6 actuator paths (issue 5; conversion documented in paths.py) ----------
def table6_start() -> Actuation:
    """The common start q_aI = (0, 0, 0.195, 0.115) of the paper's Table 6 paths (Table 5 robot)."""
    from .paths import TABLE6_START

    return TABLE6_START


def table6_path(k: int, stride: int = 1) -> list[Actuation]:
    """The paper's Table 6 path ``k`` (1..4) on the Table 5 robot, as a list of actuations.

    Every actuator moves by its own increment per sample and stops at its end value (see
    ``ctr_casadi.paths.table6_actuations`` for the conversion to this project's conventions);
    ``stride`` keeps every stride-th sample (the start and the end are always kept).
    """
    from .paths import table6_actuations

    return table6_actuations(k, stride=stride)
