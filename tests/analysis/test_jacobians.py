"""Exact tip Jacobians (implicit function theorem on the graph) against central finite
differences of the solve, in Python and in the generated C."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.analysis.jacobians import rotation_vector, tip_jacobians

from .. import references
from ..conftest import TIGHT_SOLVER

STEPS = 4
RELATIVE = 1e-5


@pytest.fixture(scope="module")
def model(table2):
    return cc.CosseratModel(table2, steps_per_segment=STEPS, settings=TIGHT_SOLVER)


@pytest.fixture(scope="module")
def solution(model, table3_loads):
    solution = model.solve(cc.Actuation(alpha=(0.0, 0.4, 0.8), beta=(0.12, 0.07, 0.06)), table3_loads)
    assert solution.converged
    return solution


def pose_change(solved, reference):
    """(tip position, rotation vector of R R_ref^-1): the quantities the Jacobians differentiate."""
    return np.concatenate([solved.tip_position, rotation_vector(solved.tip_rotation @ np.linalg.inv(reference.tip_rotation))])


def assert_columns_close(exact, finite_difference):
    scale = np.abs(exact).max(axis=0)
    assert np.all(scale > 0)
    error = np.abs(exact - finite_difference).max(axis=0) / scale
    assert np.all(error <= RELATIVE), error


def actuation_differences(model, solution, h=1e-6):
    """Central finite differences of the tip pose w.r.t. the actuation, warm-started solves."""
    columns = []
    for k in range(solution.actuation.q.size):
        poses = []
        for sign in (1, -1):
            q = solution.actuation.q.copy()
            q[k] += sign * h
            solved = model.solve(cc.Actuation.from_q(q), solution.loads, guess=solution.unknowns)
            assert solved.converged
            poses.append(pose_change(solved, solution))
        columns.append((poses[0] - poses[1]) / (2 * h))
    return np.column_stack(columns)


def test_actuation_jacobian_matches_central_differences(model, solution):
    jac, _ = tip_jacobians(model, solution)
    assert jac.shape == (6, 6)
    assert solution.jacobian_actuation is jac
    assert_columns_close(jac, actuation_differences(model, solution))


def test_compliance_matches_central_differences(model, solution):
    _, compliance = tip_jacobians(model, solution)
    assert compliance.shape == (6, 6)
    assert solution.compliance is compliance
    h = 1e-6
    base_force = np.array(solution.loads.tip_forces[0])
    fd = np.zeros_like(compliance)
    for k in range(6):
        poses = []
        for sign in (1, -1):
            force, moment = base_force.copy(), np.zeros(3)
            (force if k < 3 else moment)[k % 3] += sign * h
            loads = cc.Loads(tip_forces={**solution.loads.tip_forces, 0: tuple(force)}, tip_moment=tuple(moment))
            solved = model.solve(solution.actuation, loads, guess=solution.unknowns)
            assert solved.converged
            poses.append(pose_change(solved, solution))
        fd[:, k] = (poses[0] - poses[1]) / (2 * h)
    assert_columns_close(compliance, fd)


def test_compliance_of_straight_tubes_is_the_stepped_cantilever(model, table2):
    # Straight tubes, unloaded: the compliance at zero load is that of the linear stepped
    # cantilever (overlapping tubes add their EI), the same about x and y, zero axially.
    straight = cc.Robot(tuple(
        cc.Tube(t.inner_diameter, t.outer_diameter, t.straight_length, t.curved_length, 0.0,
                t.youngs_modulus, t.shear_modulus)
        for t in table2.tubes
    ))
    actuation = cc.Actuation(alpha=(0.0, 0.0, 0.0), beta=(0.12, 0.07, 0.06))
    rod = cc.CosseratModel(straight, steps_per_segment=STEPS)
    _, compliance = tip_jacobians(rod, rod.solve(actuation))
    tips = actuation.tip_arc_lengths(straight)
    ei = [t.bending_stiffness for t in straight.tubes]
    sections = [(0.0, tips[2], sum(ei)), (tips[2], tips[1], ei[0] + ei[1]), (tips[1], tips[0], ei[0])]
    expected = references.stepped_cantilever_compliance(sections)
    # rows/columns (x, rotation about y) <- (Fx, My); and (y, rotation about -x) <- (Fy, -Mx)
    np.testing.assert_allclose(compliance[np.ix_([0, 4], [0, 4])], expected, rtol=1e-9)
    np.testing.assert_allclose(compliance[np.ix_([1, 3], [1, 3])] * np.array([[1, -1], [-1, 1]]), expected, rtol=1e-9)
    assert abs(compliance[2, 2]) <= 1e-9 * compliance[0, 0]


def test_unconverged_solution_is_rejected(model, solution):
    bad = cc.Solution(**{**solution.__dict__, "converged": False})
    with pytest.raises(ValueError, match="converged"):
        tip_jacobians(model, bad)
    with pytest.raises(ValueError, match="Solution"):
        tip_jacobians(model, "solution")


def test_generated_jacobians_equal_python(model, solution, build_dir):
    generated = cc.codegen.generate(model, out_dir=build_dir)
    jac, compliance = tip_jacobians(model, solution)
    c_solution = cc.Solution(**{**solution.__dict__})
    jac_c, compliance_c = generated.tip_jacobians(c_solution)
    np.testing.assert_allclose(jac_c, jac, rtol=0, atol=1e-12 * np.abs(jac).max())
    np.testing.assert_allclose(compliance_c, compliance, rtol=0, atol=1e-12 * np.abs(compliance).max())
    assert c_solution.jacobian_actuation is jac_c


def test_pcc_jacobians_have_no_unknowns_and_zero_compliance(table2):
    """PCC has no unknowns (the implicit part drops out) and ignores loads (zero compliance)."""
    pcc = cc.PCCModel(table2)
    solution = pcc.solve(cc.Actuation(alpha=(0.0, 0.4, 0.8), beta=(0.12, 0.07, 0.06)))
    jac, compliance = tip_jacobians(pcc, solution)
    np.testing.assert_array_equal(compliance, 0.0)
    assert_columns_close(jac, actuation_differences(pcc, solution))
