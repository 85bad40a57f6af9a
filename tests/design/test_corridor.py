"""The access corridor of the design NLP: its checks, and the smooth constraint the NLP uses
implies the exact region (conservative)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from ctr_casadi.design.corridor import Corridor, smooth_constraint


@pytest.mark.parametrize("field, value", [("bend_radius", 0.0), ("length", 1.0), ("radius", 1e-4),
                                          ("clearance", -1e-3), ("softness", 0.5), ("plane_angle", math.inf)])
def test_corridor_rejects_invalid_fields(field, value):
    with pytest.raises(ValueError, match=field):
        Corridor(**{field: value})


def test_smooth_corridor_constraint_implies_the_exact_region():
    corridor = Corridor()
    rng = np.random.default_rng(0)
    centre = corridor.centreline(200)
    points = centre[rng.integers(0, len(centre), 4000)] + rng.normal(scale=corridor.radius, size=(4000, 3))
    points = np.vstack([points, corridor.exit_point() + rng.normal(scale=0.01, size=(1000, 3))])
    smooth = np.asarray(ca.Function("g", [], [smooth_constraint(ca.DM(points.T), ca.DM(corridor.parameters()))])()["o0"]).ravel()
    exact = corridor.exact_values(points)
    assert np.any(smooth <= 0) and np.any(smooth > 0)
    assert np.all(exact[smooth <= 0] <= 1e-12)  # conservative: smooth inside => inside
    # the centreline is inside, a point 2 radii off the middle of the corridor is not
    assert corridor.inside(centre[1:-1]).all()
    middle = centre[len(centre) // 2]
    assert not corridor.inside(middle + 2 * corridor.radius * corridor.binormal())[0]
