"""The paper's internal loop (Theorem 2) on the PCS model's paper formulation, beside Newton."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.numerics.lyapunov import LyapunovSettings

from ..conftest import SAME_ROOT

TIGHT = LyapunovSettings(torsion_tolerance=1e-10, position_tolerance=1e-11, max_iter=3000)


@pytest.fixture(scope="module")
def paper_model(table2):
    return cc.PCSModel(table2, pieces_per_section=5, order=2, formulation="paper", lyapunov_settings=TIGHT)


@pytest.fixture(scope="module")
def shooting_model(table2):
    return cc.PCSModel(table2, pieces_per_section=5, order=2)


@pytest.mark.parametrize("scale", (0.1, 0.5))
def test_converged_loop_reaches_the_newton_solution(paper_model, shooting_model, scale, demo_actuation, table3_loads):
    actuation, loads = demo_actuation, table3_loads.scaled(scale)
    newton = paper_model.solve(actuation, loads)
    loop = paper_model.solve(actuation, loads, solver="lyapunov")
    print(f"\nTable 3 x {scale}: Lyapunov {loop.iterations} iterations, {loop.solve_time_s:.3f} s; "
          f"Newton {newton.iterations} iterations ({newton.strategy}), {newton.solve_time_s:.3f} s")
    assert newton.converged and loop.converged and loop.strategy == "lyapunov"
    assert 0 < loop.iterations <= TIGHT.max_iter
    np.testing.assert_allclose(loop.backbone, newton.backbone, rtol=0, atol=SAME_ROOT)
    shooting = shooting_model.solve(actuation, loads)
    np.testing.assert_allclose(loop.tip_position, shooting.tip_position, rtol=0, atol=SAME_ROOT)


@pytest.mark.parametrize("position_tolerance", (1e-6, None))
def test_paper_criterion_stops_below_the_torsion_threshold(table2, position_tolerance, demo_actuation, table3_loads):
    settings = LyapunovSettings(position_tolerance=position_tolerance)
    model = cc.PCSModel(table2, pieces_per_section=5, formulation="paper", solver="lyapunov", lyapunov_settings=settings)
    assert model.lyapunov_settings.torsion_tolerance == 0.1
    solution = model.solve(demo_actuation, table3_loads.scaled(0.5))
    print(f"\n||tau_L - tau_w|| < 0.1 1/m, position tolerance {position_tolerance}: {solution.iterations} iterations")
    assert solution.converged and solution.strategy == "lyapunov"
    error = solution.extras["distal_torsion"] - solution.extras["distal_torsion_target"]
    assert np.linalg.norm(error) < 0.1
    if position_tolerance is not None:
        fed_back = solution.unknowns[3:].reshape(-1, 3)
        assert np.max(np.abs(fed_back - solution.extras["corner_positions"].T)) < position_tolerance


def test_converged_loop_is_an_equilibrium_of_the_shooting_formulation(paper_model, shooting_model, table2, demo_actuation,
                                                                       table3_loads):
    """Under the full Table 3 load the loop (from the paper's PCC start) may settle on another
    equilibrium than continuation-Newton (an unstable one: status UNSTABLE, not converged);
    whatever root it reaches must solve the same equations."""
    actuation, loads = demo_actuation, table3_loads
    loop = paper_model.solve(actuation, loads, solver="lyapunov")
    assert loop.status in (cc.SolveStatus.CONVERGED, cc.SolveStatus.UNSTABLE)
    assert loop.converged == (loop.status is cc.SolveStatus.CONVERGED) and loop.converged == loop.stable
    q, w, p = paper_model.encode(actuation, loads)
    states = np.asarray(paper_model.graph.call({"z": loop.unknowns, "q": q, "w": w, "p": p})["states"])
    ei_total = sum(t.bending_stiffness for t in table2.tubes)
    m0 = states[paper_model.state_layout.moment, 0]  # the base moment that eq. 6 gave with the fed-back corners
    guess = np.concatenate([m0[:2] / ei_total, loop.unknowns[:3], [m0[2] / ei_total]])
    residual = np.asarray(shooting_model.residual_function(guess, q, w, p)).ravel()
    assert np.max(np.abs(residual)) < 1e-8


def test_loop_says_so_when_it_does_not_converge(table2, demo_actuation, table3_loads):
    settings = LyapunovSettings(torsion_tolerance=1e-12, position_tolerance=1e-14, max_iter=3)
    model = cc.PCSModel(table2, pieces_per_section=5, formulation="paper", lyapunov_settings=settings)
    solution = model.solve(demo_actuation, table3_loads, solver="lyapunov")
    assert not solution.converged
    assert solution.iterations == 3
    assert solution.residual_norm > 1e-12


@pytest.mark.slow  # ~20 CPU s: 6 x 30 chord iterations of the paper formulation
def test_torsional_jacobian_is_the_total_derivative(paper_model, demo_actuation, table3_loads):
    """T (eq. 34) equals the derivative of tau_L along the P fixed point, by finite differences."""
    actuation, loads = demo_actuation, table3_loads.scaled(0.5)
    solution = paper_model.solve(actuation, loads)
    q, w, p = paper_model.encode(actuation, loads)
    solver = paper_model.lyapunov_solver
    T = solver.torsional_jacobian(solution.unknowns, q, w, p)
    # Chord iterations on the P block (its Jacobian at the solution) hold tau_0 and find P.
    chord = np.asarray(paper_model.shooting_jacobian_function(solution.unknowns, q, w, p))[3:, 3:]
    step = 1e-6
    columns = []
    for k in range(3):
        shifted = []
        for sign in (1, -1):
            tau0 = solution.unknowns[:3].copy()
            tau0[k] += sign * step
            z = solution.unknowns.copy()
            z[:3] = tau0
            for _ in range(30):
                r = np.asarray(paper_model.residual_function(z, q, w, p)).ravel()
                z[3:] -= np.linalg.solve(chord, r[3:])
            assert np.max(np.abs(r[3:])) < 1e-13
            tau_l = np.asarray(paper_model.graph.call({"z": z, "q": q, "w": w, "p": p})["distal_torsion"]).ravel()
            shifted.append(tau_l)
        columns.append((shifted[0] - shifted[1]) / (2 * step))
    np.testing.assert_allclose(T, np.column_stack(columns), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"torsion_tolerance": 0.0}, "torsion_tolerance"),
        ({"position_tolerance": -1.0}, "position_tolerance"),
        ({"jacobian_period": 0}, "jacobian_period"),
        ({"gain": 2.5}, "gain"),
        ({"max_iter": 1.5}, "max_iter"),
    ],
)
def test_bad_settings_are_value_errors(kwargs, field):
    with pytest.raises(ValueError, match=field):
        LyapunovSettings(**kwargs)


def test_lyapunov_needs_the_paper_formulation(table2, shooting_model, demo_actuation):
    with pytest.raises(ValueError, match="formulation"):
        shooting_model.solve(demo_actuation, solver="lyapunov")
    with pytest.raises(ValueError, match="formulation"):
        shooting_model.lyapunov_solver
