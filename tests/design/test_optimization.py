"""``cc.design.optimize`` end to end on small robots built in Python (2 and 4 tubes, VM kernels,
2 PCS pieces per section): the targets are tips of ANOTHER design of the same robot (other
precurvatures) solved by the model at known actuations, so they are reachable; the optimum must
reach every one, checked here by cold solves of our own beside the result's verification."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen.functions import FunctionBuildSettings

PIECES = 2
SETTINGS = cc.design.DesignSettings(pieces_per_section=PIECES, max_iter=80, initial_samples=60, cosserat_steps=8,
                                    build=FunctionBuildSettings(backend="vm"))
LOADS = cc.Loads(tip_forces={0: (0.0, -0.01, 0.0)})
#: Cosserat vs PCS (order 2) tip gap allowed, % of the exposed length: the PCS model's own error
#: (README: 0.64 % max at 5 pieces on loaded Table 2 cases), not a design failure.
PCS_MODEL_ERROR_PERCENT = 0.64


def four_tube_robot() -> cc.Robot:
    outer = cc.Tube(0.00095, 0.00105, 0.065, 0.040, 4.0, 70e9, 26.3e9, name="outer")
    return cc.Robot(cc.presets.table2().tubes + (outer,), name="four")


def reachable_targets(robot, factors, actuations) -> np.ndarray:
    """Tips of the robot with its precurvatures scaled by ``factors`` (PCS, the NLP's model)."""
    other = cc.Robot(tuple(dataclasses.replace(t, precurvature=t.precurvature * f) for t, f in zip(robot.tubes, factors)))
    model = cc.PCSModel(other, pieces_per_section=PIECES, point_force_slots=0)
    return np.array([model.solve(a, LOADS).tip_position for a in actuations])


def check_result(result, robot, targets):
    n = robot.n_tubes
    assert isinstance(result.robot, cc.Robot) and result.robot.n_tubes == n
    assert [t.name for t in result.robot.tubes] == [t.name for t in robot.tubes]
    assert result.actuations.shape == (len(targets), 2 * n)
    assert result.parameters[:n] == tuple(f"precurvature[{i}]" for i in range(n))
    # the total lengths are kept (curved length free, straight length not)
    np.testing.assert_allclose([t.length for t in result.robot.tubes], [t.length for t in robot.tubes], rtol=0, atol=1e-15)
    assert result.verified, result.table()
    for row in result.table():
        assert row["pcs_converged"] and row["pcs_tip_error_mm"] <= 0.1
        assert row["cosserat_converged"] and row["cosserat_pcs_gap_percent"] <= PCS_MODEL_ERROR_PERCENT
        assert row["stability_margin"] >= SETTINGS.stability_floor
    # our own cold solves of the returned robot at the returned actuations
    model = cc.PCSModel(result.robot, pieces_per_section=PIECES, point_force_slots=0)
    for q, target in zip(result.actuations, targets):
        solution = model.solve(cc.Actuation.from_q(q), LOADS)
        assert solution.converged and np.linalg.norm(solution.tip_position - target) <= 1e-4
    strains = [t.precurvature * t.outer_diameter / 2 for t in result.robot.tubes]
    assert max(strains) <= SETTINGS.strain_limit


def test_two_tube_design_reaches_its_targets():
    robot = cc.presets.table5()
    actuations = [cc.Actuation((0.0, 1.0), (0.08, 0.04)), cc.Actuation((2.0, 1.2), (0.10, 0.05)),
                  cc.Actuation((-1.5, -2.0), (0.07, 0.03))]
    targets = reachable_targets(robot, (1.3, 0.8), actuations)
    result = cc.design.optimize(robot, targets, settings=SETTINGS, loads=LOADS)
    check_result(result, robot, targets)
    assert np.max(np.abs(result.design - result.design_start) / result.design_start) > 0.01


def test_four_tube_design_reaches_its_targets():
    robot = four_tube_robot()
    actuations = [cc.Actuation((0.0, 1.0, 0.5, -0.3), (0.14, 0.07, 0.05, 0.03)),
                  cc.Actuation((2.0, 1.2, 2.5, 1.8), (0.15, 0.08, 0.06, 0.04))]
    targets = reachable_targets(robot, (1.2, 0.8, 1.3, 1.1), actuations)
    result = cc.design.optimize(robot, targets, settings=SETTINGS, loads=LOADS)
    check_result(result, robot, targets)


@pytest.mark.parametrize("kwargs, message", [
    ({"targets": np.zeros((2, 2))}, "targets must be a .K, 3. array"),
    ({"targets": [[0.0, 0.0, np.nan]]}, "targets must be finite"),
    ({"free": ("precurvatur",)}, "did you mean 'precurvature'"),
    ({"free": ("precurvature[5]",)}, "names tube 5, the robot has 2"),
    ({"free": ("outer_diameter",)}, "bounds must give outer_diameter"),
    ({"bounds": {"curved_length": (0.2, 0.1)}}, r"bounds\['curved_length'\] must have low <= high"),
    ({"bounds": {"straight_length": (0.0, 1.0)}}, "is not free"),
    ({"bounds": {"precurvature": (0.0, 1.0)}}, "outside the bounds of precurvature"),
    ({"settings": "quick"}, "settings must be a DesignSettings"),
])
def test_bad_problems_are_refused_with_the_field(kwargs, message):
    arguments = {"robot": cc.presets.table5(), "targets": [[0.0, 0.0, 0.2]], **kwargs}
    with pytest.raises(ValueError, match=message):
        cc.design.DesignProblem(**arguments)
