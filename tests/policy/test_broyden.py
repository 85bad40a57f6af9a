"""Broyden's method in the generated solve (``policy.broyden``): it reaches fast_newton's root,
a miss falls back to fast_newton, its form from the exact Jacobian at the start, and the cold
solve finds the same roots and statuses with it as without it."""

import casadi as ca
import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen import CodegenSettings
from ctr_casadi.numerics.convergence import is_converged, residual_norm
from ctr_casadi.policy.broyden import broyden_function, quasi_newton, quasi_newton_from_start
from ctr_casadi.policy.pieces import _unloaded, rootfinder
from ctr_casadi.policy.solve import solve_functions

from ..conftest import COLD_HEAVY_ACTUATIONS


@pytest.fixture(scope="module")
def model(table2):
    return cc.PCSModel(table2, pieces_per_section=2, order=2, point_force_slots=0)


@pytest.fixture(scope="module")
def stage(model, table3_loads):
    """A load ramp's first stage on a heavy cold case: the unloaded root z_free, the Jacobian
    there, and (q, w, p) at a tenth of the load, where the root moves far (max|dz| = 0.5)."""
    q, w, p = model.encode(COLD_HEAVY_ACTUATIONS[1], table3_loads)
    w_free = np.asarray(ca.DM(_unloaded(model, ca.DM(w)))).ravel()
    newton = rootfinder(model, CodegenSettings())
    z_free = np.asarray(newton(np.zeros(model.n_unknowns), q, w_free, p)).ravel()
    jacobian = np.asarray(newton.get_function("jac_g_x")(z_free, q, w_free, p)[0])
    return z_free, jacobian, q, w_free + 0.1 * (w - w_free), p


def _norm(model, z, q, w, p):
    return residual_norm(model.residual_function(z, q, w, p), z)


def test_broyden_reaches_the_newton_root_from_the_last_roots_jacobian(model, stage):
    z_free, jacobian, q, w, p = stage
    settings = CodegenSettings()
    z, converged = broyden_function(model, settings)(z_free, np.linalg.inv(jacobian), q, w, p)
    z = np.asarray(z).ravel()
    newton = np.asarray(rootfinder(model, settings)(z_free, q, w, p)).ravel()
    assert np.max(np.abs(newton - z_free)) > 0.4  # a real step, not a root already
    assert float(converged) == 1.0 and is_converged(_norm(model, z, q, w, p), settings.tolerance)
    np.testing.assert_allclose(z, newton, rtol=0, atol=1e-8)


def test_a_broyden_miss_falls_back_to_fast_newton(model, stage):
    # two residual evaluations cannot reach 1e-9 from this far: the flag says so, and quasi_newton
    # then returns exactly fast_newton's iterate from the same start
    z_free, jacobian, q, w, p = stage
    settings = CodegenSettings(corrector_broyden_iterations=2)
    H = np.linalg.inv(jacobian)
    z, converged = broyden_function(model, settings)(z_free, H, q, w, p)
    assert float(converged) == 0.0
    newton = rootfinder(model, settings)
    solved = np.asarray(quasi_newton(model, settings, newton)(z_free, H, q, w, p)).ravel()
    np.testing.assert_array_equal(solved, np.asarray(newton(z_free, q, w, p)).ravel())


def test_quasi_newton_from_the_start_is_broyden_on_the_jacobian_there(model, stage):
    # the unloaded solve's and the polish's form: the exact Jacobian at z0, then Broyden; with
    # corrector_broyden_iterations=0 fast_newton alone, exactly
    z_free, jacobian, q, w, p = stage
    newton = rootfinder(model, CodegenSettings())
    solved = np.asarray(quasi_newton_from_start(model, CodegenSettings(), newton)(z_free, q, w, p)).ravel()
    z, converged = broyden_function(model, CodegenSettings())(z_free, np.linalg.inv(jacobian), q, w, p)
    assert float(converged) == 1.0
    np.testing.assert_allclose(solved, np.asarray(z).ravel(), rtol=0, atol=1e-10)
    assert not np.array_equal(solved, np.asarray(newton(z_free, q, w, p)).ravel())
    alone = quasi_newton_from_start(model, CodegenSettings(corrector_broyden_iterations=0), newton)
    np.testing.assert_array_equal(np.asarray(alone(z_free, q, w, p)).ravel(), np.asarray(newton(z_free, q, w, p)).ravel())


def test_a_non_finite_step_stops_broyden_unconverged(model, stage):
    z_free, jacobian, q, w, p = stage
    z, converged = broyden_function(model, CodegenSettings())(z_free, np.full_like(jacobian, np.nan), q, w, p)
    assert float(converged) == 0.0


@pytest.mark.parametrize("actuation", COLD_HEAVY_ACTUATIONS)
def test_the_cold_solve_finds_the_same_root_with_and_without_broyden(model, actuation, table3_loads):
    # the cold heavy start runs the unloaded solve, the ramp and the final solve; with Broyden in
    # all three the same stages are accepted, so the same root and status. The unknowns are not
    # bitwise fast_newton's: Broyden's iterates answered (had every Broyden solve missed, each
    # fast_newton fallback would run from the same start, and the results would be identical).
    q, w, p = model.encode(actuation, table3_loads)
    z0 = model.default_guess(q, w, p)
    results = {}
    for iterations in (0, CodegenSettings().corrector_broyden_iterations):
        solve = solve_functions(model, CodegenSettings(corrector_broyden_iterations=iterations,
                                                       coarse_continuation=False))["solve"]
        results[iterations] = dict(zip(solve.name_out(), solve.call([q, w, p, z0, 1])))
    without, with_broyden = results[0], results[CodegenSettings().corrector_broyden_iterations]
    assert float(without["load_continuation"]) == float(with_broyden["load_continuation"]) == 1.0
    assert int(with_broyden["status"]) == int(without["status"]) == int(cc.SolveStatus.CONVERGED)
    np.testing.assert_allclose(np.asarray(with_broyden["tip_position"]), np.asarray(without["tip_position"]),
                               rtol=0, atol=1e-10)
    assert not np.array_equal(np.asarray(with_broyden["z"]), np.asarray(without["z"]))
