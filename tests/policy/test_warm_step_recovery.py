"""Stage 3 of the warm step: when the full solve from the guess fails, the cold solve (from z = 0,
the load ramp from the unloaded robot) runs, and the outputs say so (stage 3, its own status).

The case is the tail benchmark's snap: the random actuator walk of the Table 2 robot under the
Table 3 forces without the alpha box (``bench.walks.random_walk`` on ``walk_robots()[0]`` with
``alpha=(-inf, inf)``, ``WalkSettings()``: seed 0) twists the tubes against each other until the
branch the controller follows ends. On the small PCS model below (1 piece per section, order 2,
no point-force slots) the compiled warm step, carrying (z, J) from the latest converged step,
first fails at step 84 515 with BRANCH_CHANGED from stage 2; ``SNAP_Q`` is that step's actuation
and ``SNAP_Z0`` the root of step 84 514 it started from (replayed, inputs only: every expected
value below is computed here). Evaluated in the virtual machine (no compile)."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen import CodegenSettings, warm_step_function
from ctr_casadi.policy.solve import solve_functions
from ctr_casadi.policy.warm_step import warm_step_bound, warm_step_evaluations

#: The walk's actuation [alpha | beta] at the snap (step 84 515 of the small model's walk).
SNAP_Q = np.array([4.686344409746017, 0.19442543339663448, -0.4904037432282013,
                   0.1302762392582235, 0.08641489622779275, 0.06958847681194368])
#: The carried root of the step before (on the twisted branch that ends there).
SNAP_Z0 = np.array([-4.033032789735298, -10.19411289678636, -4.757188339756512,
                    0.5440345588751335, 0.1548684759576407, -0.06126312315883564])


@pytest.fixture(scope="module")
def small_model(table2):
    return cc.PCSModel(table2, pieces_per_section=1, order=2, point_force_slots=0)


@pytest.fixture(scope="module")
def snap(small_model, table3_loads):
    """(q, w, p) of the snap."""
    _, w, p = small_model.encode(cc.Actuation.from_q(SNAP_Q), table3_loads)
    return SNAP_Q, w, p


def _outputs(function, *args) -> dict:
    return {name: np.asarray(value) for name, value in zip(function.name_out(), function.call(list(args)))}


def _status(out) -> cc.SolveStatus:
    return cc.SolveStatus(int(out["status"].item()))


def _check_cold_root(model, out, cold, q, w, p, settings, stage=3):
    """``out`` (a warm step) returned ``stage``'s converged root: the cold solve's z, its residual
    and the exact Jacobian there, on the reference det sign."""
    assert int(out["stage"].item()) == stage and int(out["chord_steps"].item()) == -1
    assert _status(out) is cc.SolveStatus.CONVERGED and out["converged"].item() == 1.0
    z = out["z"].ravel()
    np.testing.assert_allclose(z, cold["z"].ravel(), rtol=0, atol=1e-12)
    residual = np.abs(np.asarray(model.residual_function(z, q, w, p)).ravel()).max()
    assert residual <= settings.tolerance
    assert out["residual_norm"].item() == pytest.approx(residual, rel=0, abs=1e-15)
    exact = np.asarray(model.shooting_jacobian_function(z, q, w, p))
    np.testing.assert_allclose(out["jacobian"], exact, rtol=0, atol=1e-12 * np.abs(exact).max())
    assert np.sign(np.linalg.det(exact)) == model.reference_det_sign


def test_the_snap_is_recovered_by_the_full_solves_ramp(small_model, snap):
    """Direct Newton from the carried root fails after the snap; the full solve's fallback ramps
    the load from the unloaded robot solved from zeros (not from the guess), so stage 2 already
    lands on the cold solve's root, for a carried failed z (not finite) too."""
    model, (q, w, p), settings = small_model, snap, CodegenSettings()
    n_z = model.n_unknowns
    tip = solve_functions(model, settings)["solve_tip"]
    direct = _outputs(solve_functions(model, CodegenSettings(continuation=False))["solve_tip"], q, w, p, SNAP_Z0, 0)
    assert _status(direct) is not cc.SolveStatus.CONVERGED  # the case: Newton from the guess fails
    cold = _outputs(tip, q, w, p, np.zeros(n_z), 1)
    assert _status(cold) is cc.SolveStatus.CONVERGED
    from_guess = _outputs(tip, q, w, p, SNAP_Z0, 0)
    np.testing.assert_allclose(from_guess["z"], cold["z"], rtol=0, atol=1e-12)
    step = warm_step_function(model, settings)
    for carried in (SNAP_Z0, np.r_[np.nan, np.zeros(n_z - 1)]):
        out = _outputs(step, q, w, p, carried, np.zeros((n_z, n_z)))
        _check_cold_root(model, out, cold, q, w, p, settings, stage=2)
    assert warm_step_evaluations(2, -1, settings) is None


def test_a_zero_guess_is_an_ordinary_guess(small_model, snap):
    # z0 = 0 is a guess like any other (cold_start is the cold start): stage 2 is the full solve
    # from it (direct Newton first), and the step ends on the cold solve's root either way
    model, (q, w, p) = small_model, snap
    n_z = model.n_unknowns
    cold = _outputs(solve_functions(model)["solve_tip"], q, w, p, np.zeros(n_z), 1)
    out = _outputs(warm_step_function(model), q, w, p, np.zeros(n_z), np.zeros((n_z, n_z)))
    assert int(out["stage"].item()) in (2, 3) and _status(out) is cc.SolveStatus.CONVERGED
    np.testing.assert_allclose(out["tip_position"], cold["tip_position"], rtol=0, atol=1e-12)


def test_a_failed_cold_solve_reports_its_own_status(small_model, snap):
    # Every stage too weak (one Newton iteration, no load ramp): stage 3 ran and its status is
    # the cold solve's, not stage 2's.
    model, (q, w, p) = small_model, snap
    weak = CodegenSettings(warm_chord_iterations=1, max_iter=1, continuation=False)
    n_z = model.n_unknowns
    tip = solve_functions(model, weak)["solve_tip"]
    cold = _outputs(tip, q, w, p, np.zeros(n_z), 1)
    assert _status(cold) is not cc.SolveStatus.CONVERGED
    out = _outputs(warm_step_function(model, weak), q, w, p, SNAP_Z0, np.zeros((n_z, n_z)))
    assert int(out["stage"].item()) == 3 and out["converged"].item() == 0.0
    assert _status(out) is _status(cold)
    # the cold solve's iterate (NaN where it is NaN), not stage 2's
    np.testing.assert_allclose(out["z"].ravel(), cold["z"].ravel(), rtol=0, atol=1e-12)


def test_the_bounded_step_has_no_solve_stages(small_model, snap):
    # warm_step_full_solve=False: neither the full nor the cold solve; the bound is unchanged
    model, (q, w, p) = small_model, snap
    bounded = CodegenSettings(warm_step_full_solve=False)
    n_z = model.n_unknowns
    out = _outputs(warm_step_function(model, bounded), q, w, p, SNAP_Z0, np.zeros((n_z, n_z)))
    assert int(out["stage"].item()) == 1 and out["converged"].item() == 0.0
    assert _status(out) in (cc.SolveStatus.ITERATION_LIMIT, cc.SolveStatus.NON_FINITE)
    chord = bounded.warm_chord_iterations
    assert warm_step_bound(bounded) == (2 * (chord + 1), 1)
