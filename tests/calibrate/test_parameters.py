"""The parameter space: names, groups, the map to the design and the registration."""

from __future__ import annotations

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.calibrate.parameters import ParameterSpace, cayley, cayley_vector


def test_nominal_parameters_give_the_nominal_robot():
    robot = cc.presets.table2()
    space = ParameterSpace(robot)
    theta = space.nominal()
    assert np.allclose(space.design(theta, robot.design_vector()), robot.design_vector(), rtol=1e-15, atol=0)
    calibrated = space.robot_at(theta)
    assert calibrated.tubes == robot.tubes
    assert calibrated.calibration.alpha_offset == (0.0,) * 3 and calibrated.calibration.translation == (0.0,) * 3


def test_stiffness_and_poisson_ratio_map_to_E_and_G():
    robot = cc.presets.table5()
    space = ParameterSpace(robot)
    theta = space.nominal()
    theta[space.index("stiffness_1")] = 2.0
    theta[space.index("poisson_ratio")] = 0.25
    tube = space.robot_at(theta).tubes[1]
    nominal = robot.tubes[1]
    assert tube.youngs_modulus == pytest.approx(2 * nominal.youngs_modulus, rel=1e-15)
    # equal nominal nu for both tubes here: G = E / (2 (1 + nu)), GJ = EI / (1 + nu)
    assert tube.torsional_stiffness == pytest.approx(tube.bending_stiffness / 1.25, rel=1e-14)


def test_cayley_is_a_rotation_and_inverts():
    g = np.array([0.3, -0.2, 0.5])
    R = cayley(g)
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-15 and np.linalg.det(R) == pytest.approx(1)
    # angle 2 atan |g| about g
    assert np.arccos((np.trace(R) - 1) / 2) == pytest.approx(2 * np.arctan(np.linalg.norm(g)))
    assert R @ g == pytest.approx(g)
    assert cayley_vector(R) == pytest.approx(g, rel=1e-14)


def test_select_groups_and_unknown_names():
    space = ParameterSpace(cc.presets.table5())
    assert space.select(("registration", "stiffness_1")) == ("stiffness_1", "rotation_0", "rotation_1", "rotation_2",
                                                             "translation_0", "translation_1", "translation_2")
    assert space.select("precurvature") == ("precurvature_0", "precurvature_1")
    with pytest.raises(ValueError, match="free must name parameters"):
        space.select(("curvature",))
