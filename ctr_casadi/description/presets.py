"""The paper's robots, load cases and actuator paths, converted to SI (the paper's tables are in mm,
GPa and degrees).

Table 6 conversion (paper -> this project)
------------------------------------------
The paper (Pourafzal et al., Sec. 3.3, Table 6) gives for paths 1..4 the end translations D_1e,
D_2e [mm], the per-sample increments dD_1, dD_2 [mm], the end rotations alpha_1E, alpha_2E [deg]
and the per-sample increments d alpha_1, d alpha_2 [deg], all from the common start
q_aI = (alpha_1, alpha_2, beta_1, beta_2) = (0, 0, 0.195 m, 0.115 m).

- D_i is the base position beta_i of this project (the start 195/115 mm equals q_aI's beta, and
  the stated ranges beta_1 in [165, 225] mm, beta_2 in [105, 135] mm contain every D_e).
- The translation increments carry the opposite sign: in all four paths dD_i > 0 exactly when
  D_i decreases towards D_ie (e.g. path 1: D_1 195 -> 165 with dD_1 = +0.2; path 3: D_2 115 -> 130
  with dD_2 = -0.3). So dD_i is the *insertion* increment and beta_i(k+1) = beta_i(k) - dD_i.
- Rotations keep their sign (d alpha_i has the sign of alpha_iE - 0 in every path); degrees -> rad.
- The increments of the four actuators imply different numbers of samples (path 1: 150, 25, 360,
  300). We read "sampled at rate dq_a" as: every actuator moves by its own increment per sample
  and stops when it reaches its end value; the path has max_i ceil(|end_i - start_i| / |d_i|)
  samples after the start, and the last sample is exactly the end point.

Inconsistencies found in the paper's numbers (reported, not "fixed"):
- The paper says the outer tube's outward length at q_aI is 0.04 m, but Table 5 gives
  L_2 = 105 + 65 = 170 mm, so l_2 = 170 - 115 = 55 mm. (0.04 m would match Table 2's curved
  length 50 mm of tube 2.) The inner tube's 0.095 m = 290 - 195 mm is consistent. We use Table 5.
- Path 4 ends at alpha_1E = -270 deg, outside the stated range alpha_i in [-pi, pi]; it is kept
  as given (the base rotation is unbounded physically; -270 deg is the same pose as +90 deg).
- Path 3's dD_1 = 0.6 mm does not divide |175 - 195| = 20 mm (33.3 samples) and path 3/4's rotation
  increments 0.8 deg do not divide 90 / 270 deg (112.5 / 337.5 samples): the last increment of
  those actuators is partial.
- Table 5's row "Shear Modulus (J)" is G (26.3 GPa).
"""

from __future__ import annotations

import math

import numpy as np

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


# --- the paper's Table 6 actuator paths (Table 5 robot) -----------------------------------
#: The common start q_aI of the paper's Table 6 paths.
TABLE6_START = Actuation(alpha=(0.0, 0.0), beta=(0.195, 0.115))

#: Table 6 as printed: path -> (D_1e, D_2e, dD_1, dD_2 [mm], alpha_1E, alpha_2E, d alpha_1, d alpha_2 [deg]).
TABLE6 = {
    1: (165.0, 110.0, 0.2, 0.2, 180.0, 45.0, 0.5, 0.15),
    2: (165.0, 105.0, 0.2, 0.1, 180.0, 0.0, 0.5, 0.0),
    3: (175.0, 130.0, 0.6, -0.3, 90.0, -90.0, 0.8, -0.8),
    4: (175.0, 130.0, 0.08, -0.1, -270.0, 90.0, -0.8, 0.4),
}


def table6_path(k: int, stride: int = 1) -> list[Actuation]:
    """Table 6 path ``k`` (1..4) converted to this project's conventions (module docstring).

    Returns the start q_aI followed by every sample up to the end point; ``stride`` keeps every
    stride-th sample (the start and the end are always kept).
    """
    if isinstance(k, bool) or int(k) != k or k not in TABLE6:
        raise ValueError(f"Table 6 path must be one of 1, 2, 3, 4, got {k!r}")
    if isinstance(stride, bool) or int(stride) != stride or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    d1e, d2e, dd1, dd2, a1e, a2e, da1, da2 = TABLE6[int(k)]
    start = TABLE6_START.q
    end = np.array([math.radians(a1e), math.radians(a2e), d1e * 1e-3, d2e * 1e-3])
    # Per-sample increments in q = [alpha_1, alpha_2, beta_1, beta_2]; dD is an insertion step.
    increment = np.array([math.radians(da1), math.radians(da2), -dd1 * 1e-3, -dd2 * 1e-3])
    delta = end - start
    samples = 0
    for j in range(4):
        if delta[j] == 0.0:
            continue
        if increment[j] == 0.0 or np.sign(increment[j]) != np.sign(delta[j]):
            raise ValueError(f"Table 6 path {k}: increment {j} does not move towards its end value")
        # round() guards against 30 / 0.2 = 149.99999999999997 in floating point
        ratio = abs(delta[j] / increment[j])
        samples = max(samples, math.ceil(round(ratio, 9)))
    qs = []
    for n in range(samples + 1):
        q = start + n * increment
        # each actuator stops at its end value (the documented reading of Table 6)
        q = np.where(delta >= 0, np.minimum(q, end), np.maximum(q, end))
        q = np.where(delta == 0, start, q)
        qs.append(q)
    keep = list(range(0, samples + 1, int(stride)))
    if keep[-1] != samples:
        keep.append(samples)
    return [Actuation.from_q(qs[n]) for n in keep]


def table6_start() -> Actuation:
    """The common start q_aI = (0, 0, 0.195, 0.115) of the paper's Table 6 paths (Table 5 robot)."""
    return TABLE6_START
