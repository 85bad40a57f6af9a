"""The stability certificate on the models' graphs (``models.certificate``), against an independent
reference: a planar rod of 300 links, its energy with the dead tip load, and the eigenvalues of its
Hessian at the equilibrium the model found (tests/references.py)."""

import math

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen.backend import solve_without_cold_resolve, using
from ctr_casadi.models.certificate import certificate, jacobi_fields
from tests.references import planar_link_rod_equilibrium

FORCE = 0.5  # N along +x: F l^2 / EI = 23 (issue 20)


def straight_rod(length=0.1):
    return cc.Robot((cc.Tube(0.0, 0.5e-3, length, 0.0, 0.0, 70e9, 26e9),))


@pytest.fixture(scope="module")
def rod_model():
    return cc.CosseratModel(straight_rod(), steps_per_segment=40)


def link_angles(solution, links=300):
    """The model's tangent angle (from z toward x) at the links' midpoints."""
    tangent = solution.frames[:, :, 2]
    angle = np.unwrap(np.arctan2(tangent[:, 0], tangent[:, 2]))
    h = solution.arc_length[-1] / links
    return np.interp((np.arange(links) + 0.5) * h, solution.arc_length, angle)


@pytest.mark.parametrize("guess, tip_mm, unstable", [(None, (87.84, 29.30), False), ("zeros", (-18.42, 16.21), True)])
def test_issue_table_roots_agree_with_the_energy_hessian(rod_model, guess, tip_mm, unstable):
    act, loads = cc.Actuation((0.0,), (0.0,)), cc.Loads(tip_forces={0: (FORCE, 0.0, 0.0)})
    with using("vm"):  # the root the zero guess alone buys (model.solve re-solves it cold: test_cold_resolve.py)
        sol = rod_model.solve(act, loads) if guess is None else solve_without_cold_resolve(
            rod_model, act, loads, np.zeros(rod_model.n_unknowns))
    assert sol.residual_norm <= rod_model.settings.tolerance
    np.testing.assert_allclose(sol.tip_position[[0, 2]] * 1e3, tip_mm, atol=0.01)
    reference = planar_link_rod_equilibrium(link_angles(sol), 0.1, straight_rod().tubes[0].bending_stiffness,
                                            (FORCE, 0.0))
    assert reference["gradient"] < 1e-12
    assert np.linalg.norm(reference["tip"] - sol.tip_position[[0, 2]]) < 2e-4  # the same equilibrium
    negative = int(np.sum(reference["eigenvalues"] < 0))
    assert negative == (1 if unstable else 0)
    assert sol.status is (cc.SolveStatus.UNSTABLE if unstable else cc.SolveStatus.CONVERGED)
    assert sol.stable is (not unstable) and (sol.certificate_margin > 0) is (not unstable)
    if unstable:
        assert "conjugate point at s = " in sol.reason and " mm" in sol.reason
        assert sol.stability_margin > 0.5  # the smallest singular value did not see it


@pytest.mark.parametrize("load_ratio", [0.8, 1.2, 4.0, 9.3])
def test_euler_column_on_the_cosserat_graph(rod_model, load_ratio):
    """The straight root z = 0 under a compressive dead tip load: certified iff P < pi^2 EI / 4 L^2,
    as the link rod's Hessian says; the 3D rod buckles in two planes at once, so the det-sign test
    (sign +1 at every load: its factors come in pairs) never sees it."""
    ei = straight_rod().tubes[0].bending_stiffness
    load = load_ratio * math.pi**2 * ei / (4 * 0.1**2)
    loads = cc.Loads(tip_forces={0: (0.0, 0.0, -load)})
    q, w, p = rod_model.encode(cc.Actuation((0.0,), (0.0,)), loads)
    z = np.zeros(rod_model.n_unknowns)
    assert np.max(np.abs(np.asarray(rod_model.residual_function(z, q, w, p)))) == 0.0
    result = certificate(rod_model, z, q, w, p)
    reference = planar_link_rod_equilibrium(np.zeros(300), 0.1, ei, (0.0, -load))
    assert result.certified is (load_ratio < 1) is bool(reference["eigenvalues"][0] > 0)
    assert np.linalg.slogdet(np.asarray(rod_model.shooting_jacobian_function(z, q, w, p)))[0] == 1


def test_jacobi_frames_are_lagrangian_for_an_unloaded_robot(table2):
    """U^T P symmetric at every node (the pairing of coordinates and momenta is the symplectic one;
    RK4 keeps the form to O(h^4): 2e-8 at 10 steps per segment, a wrong pairing gives ~1e-2)."""
    model = cc.CosseratModel(table2, steps_per_segment=10)
    act = cc.Actuation((0.0, 1.57, 3.14), (0.12, 0.07, 0.06))
    with using("vm"):
        sol = model.solve(act)
    s, U, P, ends, _ = jacobi_fields(model, sol.unknowns, *model.encode(act))
    products = np.einsum("kji,kjl->kil", U, P)
    assert np.max(np.abs(products - products.transpose(0, 2, 1))) <= 1e-6 * np.max(np.abs(products))
    np.testing.assert_allclose(ends, [0.145, 0.145, 0.145, 0.085, 0.075], atol=1e-12)


def test_table2_demo_is_certified(table2, demo_actuation, table3_loads):
    with using("vm"):
        for model in (cc.CosseratModel(table2, steps_per_segment=10), cc.PCSModel(table2)):
            sol = model.solve(demo_actuation, table3_loads)
            assert sol.status is cc.SolveStatus.CONVERGED and sol.stable
            assert sol.certificate_margin > 0 and model.certificate(sol).certified


def test_symmetric_fork_fails_the_certificate():
    from tests.apps.test_paths import snap_robot
    model = cc.CosseratModel(snap_robot(), steps_per_segment=10)
    with using("vm"):
        sol = model.solve(cc.Actuation((math.pi / 2, -math.pi / 2), (0.2, 0.2)))
    assert sol.status is cc.SolveStatus.UNSTABLE and not model.certificate(sol).certified
    assert sol.certificate_margin <= 0 and "mm" in sol.reason
