"""The bounded warm step (``CodegenSettings.warm_step_full_solve=False``): a step that needs more
than its chord stages is stopped with status ITERATION_LIMIT after exactly the evaluations the
controller header promises, and those iterates are the chord/Broyden iterates recomputed here in
numpy from the model's own residual and Jacobian."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen import CodegenSettings, controller_header, warm_step_function
from ctr_casadi.policy.warm_step import warm_step_bound, warm_step_evaluations

CHORD = 2
BOUNDED = CodegenSettings(warm_chord_iterations=CHORD, warm_step_full_solve=False)
#: The default chord budget, bounded: what a controller on a smooth path would generate.
BOUNDED_DEFAULT = CodegenSettings(warm_step_full_solve=False)


@pytest.fixture(scope="module")
def small_model(table2):
    return cc.PCSModel(table2, pieces_per_section=1, order=2, point_force_slots=0)


def _outputs(step, *args) -> dict:
    return {name: np.asarray(value) for name, value in zip(step.name_out(), step.call(list(args)))}


def _chord_stage(model, q, w, p, z, jacobian, steps):
    """Stage 1 of the warm step in numpy: chord steps from z with inv(jacobian), the "good"
    Broyden update of the inverse after every step; returns (z, max|r(z)|) of the last iterate."""
    residual = lambda x: np.asarray(model.residual_function(x, q, w, p)).ravel()
    H, r = np.linalg.inv(jacobian), residual(z)
    for _ in range(steps):
        dz = -H @ r
        z = z + dz
        r_next = residual(z)
        Hy = H @ (r_next - r)
        H = H + np.outer(dz - Hy, dz @ H) / (dz @ Hy)
        r = r_next
    return z, np.abs(r).max()


def test_a_big_step_is_stopped_with_an_honest_status(small_model, table3_loads):
    model, loads = small_model, table3_loads
    start = cc.Actuation(alpha=(0.0, 0.4, 0.8), beta=(0.12, 0.07, 0.06))
    far = cc.Actuation(alpha=(0.6, 1.2, 0.0), beta=(0.11, 0.065, 0.055))
    z0 = model.solve(start, loads).unknowns
    q, w, p = model.encode(far, loads)
    step = warm_step_function(model, BOUNDED)
    out = _outputs(step, q, w, p, z0, np.zeros((z0.size, z0.size)))
    status = cc.SolveStatus(int(out["status"].item()))
    assert status is cc.SolveStatus.ITERATION_LIMIT and out["converged"].item() == 0.0
    assert int(out["stage"].item()) == 1 and int(out["chord_steps"].item()) == CHORD
    assert warm_step_evaluations(1, CHORD, BOUNDED) == warm_step_bound(BOUNDED) == (2 * (CHORD + 1), 1)
    # the returned z is stage 1's last chord iterate from z0 with the exact Jacobian at z0
    jacobian = np.asarray(model.shooting_jacobian_function(z0, q, w, p))
    z, norm = _chord_stage(model, q, w, p, z0, jacobian, CHORD)
    assert norm > BOUNDED.tolerance
    np.testing.assert_allclose(out["z"].ravel(), z, rtol=1e-9, atol=1e-12)
    assert out["residual_norm"].item() == pytest.approx(norm, rel=1e-6)
    # the same step with the fallback on solves it (stage 2): the bound, not the problem, stopped it
    unbounded = _outputs(warm_step_function(model, CodegenSettings(warm_chord_iterations=CHORD)),
                         q, w, p, z0, np.zeros((z0.size, z0.size)))
    assert int(unbounded["stage"].item()) == 2 and unbounded["converged"].item() == 1.0


def test_a_small_step_converges_within_the_bound(small_model, table3_loads):
    model, loads = small_model, table3_loads
    start = cc.Actuation(alpha=(0.0, 0.4, 0.8), beta=(0.12, 0.07, 0.06))
    near = cc.Actuation(alpha=(0.01, 0.41, 0.81), beta=(0.11995, 0.06995, 0.05995))
    solution = model.solve(start, loads)
    z0 = solution.unknowns
    q, w, p = model.encode(near, loads)
    jacobian = np.asarray(model.shooting_jacobian_function(z0, *model.encode(start, loads)))
    out = _outputs(warm_step_function(model, BOUNDED_DEFAULT), q, w, p, z0, jacobian)
    assert cc.SolveStatus(int(out["status"].item())) is cc.SolveStatus.CONVERGED
    assert out["residual_norm"].item() <= BOUNDED_DEFAULT.tolerance
    stage, chord = int(out["stage"].item()), int(out["chord_steps"].item())
    residuals, jacobians = warm_step_evaluations(stage, chord, BOUNDED_DEFAULT)
    assert stage == 0 and (residuals, jacobians) == (chord + 1, 0)
    assert residuals <= warm_step_bound(BOUNDED_DEFAULT)[0]
    np.testing.assert_allclose(out["tip_position"].ravel(), model.solve(near, loads, guess=z0).tip_position,
                               rtol=0, atol=1e-9)


def test_the_controller_header_states_the_bound(small_model):
    functions = {"warm_step": "ctr_small_warm_step"}
    bounded = controller_header(small_model, "ctr_small", functions, BOUNDED)
    residuals, jacobians = warm_step_bound(BOUNDED)
    assert f"#define CTR_SMALL_WARM_STEP_MAX_RESIDUALS {residuals}\n" in bounded
    assert f"#define CTR_SMALL_WARM_STEP_MAX_JACOBIANS {jacobians}\n" in bounded
    default = controller_header(small_model, "ctr_small", functions, CodegenSettings())
    assert warm_step_bound(CodegenSettings()) is None
    assert "#define CTR_SMALL_WARM_STEP_MAX_RESIDUALS -1\n" in default
    with pytest.raises(ValueError, match="warm_step_full_solve"):
        CodegenSettings(warm_step_full_solve="no")
