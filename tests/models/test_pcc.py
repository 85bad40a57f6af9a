"""The piecewise-constant-curvature baseline: closed form, torsionally rigid, loads ignored."""

import numpy as np
import pytest

import ctr_casadi as cc

from ..conftest import EXACT_ARC
from ..references import circular_arc_chain, torsionally_rigid_chain


@pytest.fixture(scope="module")
def pcc(table2):
    return cc.PCCModel(table2)


@pytest.mark.parametrize(
    "alpha, beta", [(0.0, (0.12, 0.07, 0.06)), (1.3, (0.15, 0.06, 0.05)), (-2.0, (0.05, 0.05, 0.05))]
)
def test_unloaded_equal_alpha_matches_closed_form_pcs_and_cosserat(table2, table2_cosserat, pcc, alpha, beta):
    actuation = cc.Actuation((alpha,) * 3, beta)
    solution = pcc.solve(actuation)
    expected = circular_arc_chain(table2, actuation)
    np.testing.assert_allclose(solution.tip_position, expected["tip_position"], rtol=0, atol=EXACT_ARC)
    np.testing.assert_allclose(solution.tip_tangent, expected["tip_tangent"], rtol=0, atol=EXACT_ARC)
    pcs = cc.PCSModel(table2, pieces_per_section=5).solve(actuation)
    np.testing.assert_allclose(solution.tip_position, pcs.tip_position, rtol=0, atol=EXACT_ARC)
    cosserat = table2_cosserat.solve(actuation)
    # Cosserat integrates the same arcs with RK4 (40 steps per segment): truncation ~1e-12 m.
    np.testing.assert_allclose(solution.tip_position, cosserat.tip_position, rtol=0, atol=1e-10)


@pytest.mark.parametrize(
    "alpha, beta", [((0.0, 1.0, 2.5), (0.12, 0.07, 0.06)), ((-2.0, 0.3, 0.3), (0.16, 0.09, 0.08))]
)
def test_relative_rotation_gives_the_stiffness_weighted_mean_precurvature(table2, pcc, alpha, beta):
    actuation = cc.Actuation(alpha, beta)
    solution = pcc.solve(actuation)
    expected = torsionally_rigid_chain(table2, actuation)
    np.testing.assert_allclose(solution.tip_position, expected["tip_position"], rtol=0, atol=EXACT_ARC)
    np.testing.assert_allclose(solution.tip_rotation, expected["tip_rotation"], rtol=0, atol=EXACT_ARC)
    # Torsionally rigid: theta_i = alpha_i everywhere, no torsion.
    np.testing.assert_array_equal(solution.twist_angle, np.tile(alpha, (solution.twist_angle.shape[0], 1)))
    np.testing.assert_array_equal(solution.torsion, 0.0)


def test_loads_are_ignored_and_pcs_differs_under_load(table2, pcc, demo_actuation, table3_loads):
    actuation = demo_actuation
    loads = table3_loads.scaled(0.5)
    free, loaded = pcc.solve(actuation), pcc.solve(actuation, loads)
    np.testing.assert_array_equal(loaded.tip_position, free.tip_position)
    pcs = cc.PCSModel(table2, pieces_per_section=5).solve(actuation, loads)
    assert pcs.converged
    assert np.linalg.norm(pcs.tip_position - loaded.tip_position) > 0.01  # > 1 cm: the load matters


def test_closed_form_solution_record(pcc, demo_actuation):
    solution = pcc.solve(demo_actuation)
    assert solution.model == "pcc"
    assert solution.converged and solution.strategy == "closed-form"
    assert solution.iterations == 0 and solution.residual_norm == 0.0
    assert solution.unknowns.size == 0 and pcc.n_unknowns == 0
    assert pcc.graph.name_in() == ["z", "q", "w", "p"]


def test_point_force_locations_are_corners(table2, demo_actuation):
    pcc = cc.PCCModel(table2, pieces_per_section=2, point_force_slots=1)
    actuation = demo_actuation
    solution = pcc.solve(actuation, cc.Loads(point_forces=[(0.0731, (0.0, 0.0, 0.0))]))
    assert np.any(np.isclose(solution.arc_length, 0.0731, rtol=0, atol=1e-15))


def test_bad_input_is_a_value_error(table2, pcc, demo_actuation):
    with pytest.raises(ValueError, match="pieces_per_section"):
        cc.PCCModel(table2, pieces_per_section=0)
    with pytest.raises(ValueError, match="solver"):
        pcc.solve(demo_actuation, solver="lyapunov")
    with pytest.raises(ValueError, match="beta"):
        pcc.solve(cc.Actuation((0, 0, 0), (0.0, 0.05, 0.0)))
