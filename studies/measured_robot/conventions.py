"""The source's conventions mapped to ours, and the nominal robot of its README.

Source (hjhdog1/ConcentricTubes, ``jointTipTrajectory_measured_short.txt``; ``data/README.md``):
tubes numbered from the OUTSIDE in (source tube 1 = outermost), base rotations right-handed about
the insertion axis (every rotation 0 bends toward +x, as ours), translations = z of each tube's
base [mm] in the frame of the outermost tube's base, tips at z = translation + length, the tracker
sensor's x axis opposite to the tip tangent.

Ours (docs/conventions.md): tube 0 innermost, so our tube i is source tube n - i; the base plate
(s = 0) is put at the outermost tube's base (source z = 0), so beta_i = -translation [m] (>= 0)
and our tip l_i = L_i - beta_i is the source's z = translation + length; alpha_i = the source's
rotation; tip tangent = -sensor x axis.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

import ctr_casadi as cc
from ctr_casadi.calibrate import MeasuredTips

DATA = Path(__file__).resolve().parent / "data" / "measured_tips.csv"
N_TUBES = 3
#: nu of every tube (the source: torsional stiffness = bending stiffness / (1 + nu), nu = 0.3).
POISSON = 0.3
#: The source's tubes, source order (outermost first): straight, curved length [mm], precurvature
#: [1/mm], bending stiffness relative to the outermost tube.
SOURCE_TUBES = ((0.0, 150.0, 1 / 265, 1.0), (17.0, 150.0, 1 / 265, 1.0), (184.0, 86.3938, 1 / 55, 2 / 7))
#: Diameters are not in the source; nitinol-like nesting tubes [m], ours innermost first (only
#: the stiffness RATIOS matter with no external load, and E is set per tube to give them).
DIAMETERS = ((0.8e-3, 1.2e-3), (1.4e-3, 1.8e-3), (2.0e-3, 2.4e-3))
#: Young's modulus of the reference (outermost) tube [Pa]: an arbitrary nitinol-like value.
REFERENCE_MODULUS = 50e9


def nominal_robot() -> cc.Robot:
    """The source's nominal robot in our order and units (module docstring)."""
    inner, outer = DIAMETERS[-1]
    reference_I = math.pi * (outer**4 - inner**4) / 64
    tubes = []
    for i, (inner, outer) in enumerate(DIAMETERS):
        straight, curved, kappa, relative = SOURCE_TUBES[N_TUBES - 1 - i]
        I = math.pi * (outer**4 - inner**4) / 64
        E = REFERENCE_MODULUS * relative * reference_I / I
        tubes.append(cc.Tube(inner, outer, straight * 1e-3, curved * 1e-3, kappa * 1e3, E, E / (2 * (1 + POISSON)),
                             name=("inner", "middle", "outer")[i]))
    return cc.Robot(tuple(tubes), name="ha_dupont_3tube",
                    notes="Ha & Dupont's lab robot (hjhdog1/ConcentricTubes), nominal values; diameters chosen, "
                          "E per tube set to the source's stiffness ratios, nu = 0.3")


def source_to_ours(rotation, translation_mm) -> np.ndarray:
    """(K, 3) source rotations [rad] and translations [mm] (source tube order, outermost first)
    -> (K, 6) our actuation [alpha | beta] (innermost first, beta in m behind the plate at the
    outermost tube's base)."""
    rotation = np.atleast_2d(np.asarray(rotation, dtype=float))
    translation = np.atleast_2d(np.asarray(translation_mm, dtype=float))
    return np.hstack([rotation[:, ::-1], -translation[:, ::-1] * 1e-3])


def read_source(path=DATA) -> tuple[MeasuredTips, np.ndarray]:
    """The source-convention CSV (``data/README.md`` columns) -> (MeasuredTips in our
    convention [m], time [s])."""
    with Path(path).open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        raise ValueError(f"{path}: no data rows")

    def table(names):
        try:
            return np.array([[float(row[name]) for name in names] for row in rows])
        except KeyError as error:
            raise ValueError(f"{path}: missing column {error}") from None

    rotation = table([f"rotation_{k}_rad" for k in (1, 2, 3)])
    translation = table([f"translation_{k}_mm" for k in (1, 2, 3)])
    tips = table(["tip_x_mm", "tip_y_mm", "tip_z_mm"]) * 1e-3
    directions = -table(["sensor_x_axis_x", "sensor_x_axis_y", "sensor_x_axis_z"])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return MeasuredTips(source_to_ours(rotation, translation), tips, directions), table(["time_s"]).ravel()
