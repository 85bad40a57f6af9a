"""The compiled backend of model.solve: how it is chosen (CTR_CASADI_BACKEND, settings), that the
compiled path gives what the same generated Functions give in CasADi's VM (1e-12), the carried Jacobian on a path, stability and tip
Jacobians, the input checks, the one no-compiler warning, a failure reported as it is, and threads.

The rest of the suite runs the VM (tests/conftest.py); here one small model (Cosserat, 4 RK4 steps
per segment) is compiled once, in the session's build folder (the same library as
tests/runtime/test_generated_model.py builds).
"""

import dataclasses
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.analysis.jacobians import tip_jacobians
from ctr_casadi.codegen import backend, functions, solve_functions, warm_step_function
from ctr_casadi.runtime import served_library
from ctr_casadi.codegen.build import build_library
from ctr_casadi.models.solution import STATE_FIELDS, LazySolution
from ctr_casadi.numerics.status import SolveStatus

from ..conftest import SAME_ROOT

LOADS = cc.presets.table3_loads()


def path(count, start=0):
    """Nearby valid actuations (a controller path)."""
    return [cc.Actuation(alpha=(0.01 * k, 0.4 + 0.01 * k, 0.8), beta=(0.12 - 5e-5 * k, 0.07, 0.06))
            for k in range(start, start + count)]


@pytest.fixture(scope="module")
def model():
    return cc.CosseratModel(cc.presets.table2(), steps_per_segment=4)


def vm_solution(model, actuation, loads, guess=None):
    with backend.using("vm"):
        return model.solve(actuation, loads, guess=guess)


def vm_strategy_of_a_cold_table3_solve(model) -> str:
    """The strategy a cold VM solve of ``path(1)[0]`` under the Table 3 loads must report: their
    load number (~50) is above ``cold_start_load_number``, so the VM follows the load from the
    unloaded robot (policy.solve), never tries direct Newton first."""
    assert model.load_number(path(1)[0], LOADS) > model.settings.cold_start_load_number
    return "fast-newton+load-continuation"


def test_the_suite_runs_the_vm_and_the_env_chooses(monkeypatch, model):
    assert backend.resolved_backend() == "vm"
    assert model.solve(path(1)[0], LOADS).strategy == vm_strategy_of_a_cold_table3_solve(model)
    previous = backend.backend_settings()
    try:
        for value in ("auto", "c", "vm"):
            monkeypatch.setenv(backend.BACKEND_ENV, value)
            backend.configure()
            assert backend.resolved_backend() == value
        monkeypatch.setenv(backend.BACKEND_ENV, "fast")
        with pytest.raises(ValueError, match=r"\$CTR_CASADI_BACKEND must be one of"):
            backend.configure()
        backend.configure(backend="c")  # the setting wins over the environment
        assert backend.resolved_backend() == "c"
    finally:
        monkeypatch.undo()
        backend.configure(previous)
    with pytest.raises(ValueError, match="backend must be one of"):
        backend.BackendSettings(backend="gpu")
    with pytest.raises(ValueError, match="announce"):
        backend.BackendSettings(announce="yes")


def test_compiled_solves_equal_the_generated_functions_in_the_vm(model, compiled):
    # Cold: <name>_solve; warm: <name>_warm_step with z and J carried; states from the graph.
    settings = backend.codegen_settings(model)
    solve, step = solve_functions(model, settings)["solve"], warm_step_function(model, settings)
    actuations = path(6)
    solution = model.solve(actuations[0], LOADS)
    assert isinstance(solution, LazySolution) and solution.strategy.startswith("fast-newton")
    q, w, p = model.encode(actuations[0], LOADS)
    named = dict(zip(solve.name_out(), (np.asarray(v) for v in solve.call([q, w, p, np.zeros(model.n_unknowns), 1]))))
    np.testing.assert_allclose(solution.unknowns, named["z"].ravel(), rtol=0, atol=1e-12)
    z, J, stages = solution.unknowns, np.zeros((model.n_unknowns,) * 2), []
    for actuation in actuations[1:]:
        solution = model.solve(actuation, LOADS, guess=solution.unknowns)
        q, w, p = model.encode(actuation, LOADS)
        named = dict(zip(step.name_out(), (np.asarray(v) for v in step.call([q, w, p, z, J]))))
        z, J = named["z"].ravel(), named["jacobian"]
        assert solution.converged and solution.strategy == f"warm-step-{int(named['stage'].item())}"
        np.testing.assert_allclose(solution.unknowns, z, rtol=0, atol=1e-12)
        np.testing.assert_allclose(solution.tip_position, named["tip_position"].ravel(), rtol=0, atol=1e-12)
        stages.append(int(named["stage"].item()))
        assert not solution.states_filled
        reference = model.solution_from_unknowns(z, q, w, p, converged=True, iterations=-1)
        for name in STATE_FIELDS:
            np.testing.assert_allclose(getattr(solution, name), getattr(reference, name), rtol=0, atol=1e-12)
    assert stages[0] == 1 and set(stages[1:]) == {0}  # a fresh J once, then the carried one


def test_compiled_and_vm_newton_reach_the_same_root(model, compiled):
    for actuation in path(3, start=10):
        mine, theirs = model.solve(actuation, LOADS), vm_solution(model, actuation, LOADS)
        assert mine.converged and theirs.converged
        assert np.abs(mine.tip_position - theirs.tip_position).max() < SAME_ROOT
        warm = model.solve(actuation, LOADS, guess=theirs.unknowns * (1 + 1e-4))
        assert warm.converged and np.abs(warm.tip_position - theirs.tip_position).max() < SAME_ROOT


def test_stability_and_tip_jacobians_equal_the_vm(model, compiled):
    solution = model.solve(path(1)[0], LOADS)
    margin, sign = model.stability(solution)
    jac, comp = tip_jacobians(model, solution)
    assert solution.jacobian_actuation is jac
    with backend.using("vm"):
        vm_margin, vm_sign = model.stability(solution)
        vm_jac, vm_comp = tip_jacobians(model, solution)
    assert sign == vm_sign and abs(margin - vm_margin) <= 1e-12 * vm_margin
    np.testing.assert_allclose(jac, vm_jac, rtol=0, atol=1e-12 * np.abs(vm_jac).max())
    np.testing.assert_allclose(comp, vm_comp, rtol=0, atol=1e-12 * np.abs(vm_comp).max())


def test_follow_path_runs_compiled_and_agrees_with_the_vm(model, compiled):
    actuations = path(12)
    result = cc.follow_path(model, actuations, LOADS)
    with backend.using("vm"):
        reference = cc.follow_path(model, actuations, LOADS)
    assert result.converged and result.snaps == reference.snaps == []
    assert [s.solution.strategy for s in result.steps[2:]] == ["warm-step-0"] * 10
    np.testing.assert_allclose(result.tip_positions, reference.tip_positions, rtol=0, atol=SAME_ROOT)
    np.testing.assert_allclose(result.stability_margins, reference.stability_margins, rtol=1e-6)


def test_another_guess_restarts_the_carried_jacobian(model, compiled):
    # The result for (actuation, guess) does not depend on what the thread solved before.
    actuations = path(4)
    guess = vm_solution(model, actuations[0], LOADS).unknowns
    first = model.solve(actuations[1], LOADS, guess=guess.copy())
    sol = first
    for actuation in actuations[2:]:
        sol = model.solve(actuation, LOADS, guess=sol.unknowns)
    again = model.solve(actuations[1], LOADS, guess=guess.copy())
    assert again.strategy == first.strategy == "warm-step-1"
    np.testing.assert_array_equal(again.unknowns, first.unknowns)
    with pytest.raises(ValueError, match="guess must have length 5"):
        model.solve(actuations[1], LOADS, guess=np.zeros(3))


def test_compiled_input_checks_are_those_of_encode(model, compiled):
    """The compiled warm solve judges the values with the generated validity: it accepts and
    rejects what ``encode`` does, with ``encode``'s message."""
    rng = np.random.default_rng(1)
    inputs = served_library.FastInputs(model)
    loads = [None, LOADS, cc.Loads(point_forces=[(0.05, (0, 0.1, 0))]), cc.Loads(point_forces=[(0.2, (0, 0.1, 0))]),
             cc.Loads(tip_forces={3: (0, 0, 1)})]
    guess = model.solve(path(1)[0], LOADS).unknowns
    accepted = rejected = 0
    for _ in range(300):
        beta = rng.uniform(-0.005, 0.2, 3)
        beta = np.sort(beta)[::-1] if rng.random() < 0.8 else beta  # mostly ordered, some not
        actuation = cc.Actuation(alpha=tuple(rng.uniform(-3, 3, 3)), beta=tuple(beta))
        load = loads[rng.integers(len(loads))]
        try:
            expected = model.encode(actuation, load)
        except ValueError as error:
            with pytest.raises(ValueError) as raised:
                model.solve(actuation, load, guess=guess)
            assert str(raised.value) == str(error)
            rejected += 1
            continue
        q, w = inputs.encode(actuation, load)
        np.testing.assert_array_equal(q, expected[0])
        np.testing.assert_array_equal(w, expected[1])
        assert model.solve(actuation, load, guess=guess).status is not SolveStatus.INVALID_INPUT
        accepted += 1
    assert accepted > 20 and rejected > 20
    with pytest.raises(ValueError, match="alpha must have length 3"):
        model.solve(cc.Actuation(alpha=(0, 0), beta=(0.1, 0.05)), LOADS, guess=np.zeros(5))
    with pytest.raises(ValueError, match="actuation must be a ctr_casadi.Actuation"):
        model.solve((0, 0, 0, 0.1, 0.05, 0.04), LOADS, guess=np.zeros(5))
    with pytest.raises(ValueError, match="loads must be a ctr_casadi.Loads"):
        model.solve(path(1)[0], {"tip": 1}, guess=np.zeros(5))


def test_no_compiler_means_the_vm_with_one_warning(model, monkeypatch, build_dir):
    monkeypatch.setattr(backend, "find_compiler", lambda preferred=None: None)
    monkeypatch.setattr(functions, "_warned_no_compiler", False)
    other = cc.CosseratModel(cc.presets.table2(), steps_per_segment=3)
    previous = backend.configure(backend="auto", build_dir=str(build_dir))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for m in (other, other, cc.CosseratModel(cc.presets.table2(), steps_per_segment=2)):
                assert m.solve(path(1)[0], LOADS).strategy == vm_strategy_of_a_cold_table3_solve(m)
        assert len([w for w in caught if "no C compiler found" in str(w.message)]) == 1
        backend.configure(backend="c", build_dir=str(build_dir))
        with pytest.raises(RuntimeError, match="no C compiler found"):
            other.solve(path(1)[0], LOADS)
    finally:
        backend.configure(previous)


def test_a_failed_compiled_solve_is_reported_as_it_is(model, compiled):
    """No silent rescue: a compiled solve that does not converge comes back as the library gave
    it (the VM would evaluate the same Function to the same answer)."""
    impatient = cc.CosseratModel(cc.presets.table2(), steps_per_segment=4,
                                 settings=cc.SolverSettings(max_iter=1, continuation=False))
    failed = impatient.solve(path(1)[0], LOADS)
    assert not failed.converged and failed.status is SolveStatus.ITERATION_LIMIT
    assert isinstance(failed, LazySolution)  # the library's answer, not a VM solve
    vm = vm_solution(impatient, path(1)[0], LOADS)
    assert vm.status is failed.status and vm.strategy == failed.strategy == "failed"
    np.testing.assert_allclose(vm.unknowns, failed.unknowns, rtol=0, atol=1e-12)


def test_pcc_and_the_lyapunov_loop_stay_in_the_vm(compiled, table2):
    pcc = cc.PCCModel(table2)
    assert pcc.solve(path(1)[0], LOADS).strategy == "closed-form" and pcc.stability(pcc.solve(path(1)[0]))[1] == 1
    assert cc.codegen.COMPILED_BACKEND.library(pcc) is None


def test_threads_share_a_model(model, compiled):
    def run(actuations):
        sol, tips = model.solve(actuations[0], LOADS), []
        for actuation in actuations[1:]:
            sol = model.solve(actuation, LOADS, guess=sol.unknowns)
            tips.append(sol.tip_position)
        return np.array(tips)

    work = [path(8, start=20 * k) for k in range(3)]
    sequential = [run(w) for w in work]
    with ThreadPoolExecutor(max_workers=3) as pool:
        threaded = list(pool.map(run, work))
    for a, b in zip(sequential, threaded):
        np.testing.assert_array_equal(a, b)


def test_build_announces_itself_once(tmp_path, capsys, model):
    import casadi as ca

    x = ca.SX.sym("x")
    f = ca.Function("tiny_f", [x], [2 * x])
    heard = []
    for _ in range(2):
        build_library(tmp_path, "tiny", "0" * 16, [f], None, "gcc", ("-O0", "-fPIC", "-shared"), {},
                      announce=heard.append)
    assert heard == [tmp_path / f"tiny_{'0' * 16}"]
    backend.announce(model, heard[0])
    line = capsys.readouterr().err
    assert line.count("\n") == 1 and "building the C library of this cosserat model in" in line
    assert str(heard[0]) in line and "CTR_CASADI_BACKEND=vm" in line


def test_a_specialized_library_solves_another_robot_in_the_vm(compiled, table2):
    """A library that embeds its robot's design cannot take another: that solve runs the same
    policy in the VM (review finding: it raised "no backend serves ...")."""
    model = cc.CosseratModel(table2, steps_per_segment=4)
    backend.use_library(model, cc.codegen.generate(model, specialize=True))
    tubes = list(table2.tubes)
    tubes[0] = dataclasses.replace(tubes[0], precurvature=1.1 * tubes[0].precurvature)
    other = cc.Robot(tuple(tubes))
    solution = model.solve(path(1)[0], LOADS, robot=other)
    reference = vm_solution(cc.CosseratModel(other, steps_per_segment=4), path(1)[0], LOADS)
    assert solution.converged and not isinstance(solution, LazySolution)
    np.testing.assert_allclose(solution.tip_position, reference.tip_position, rtol=0, atol=1e-12)


def test_an_unstable_warm_verdict_the_exact_test_overturns_is_converged(model, compiled, monkeypatch):
    """A warm step's UNSTABLE comes from its carried matrix's det sign; where the exact Jacobian
    and the certificate find the root stable, the backend reports it CONVERGED with the step's
    stage as its strategy (review finding: strategy stayed "failed")."""
    served = cc.codegen.COMPILED_BACKEND.library(model)
    real = type(served).warm_solve

    def carried_matrix_says_unstable(self, actuation, loads, guess):
        solution = real(self, actuation, loads, guess)
        solution.status, solution.converged, solution.strategy, solution.stable = (
            SolveStatus.UNSTABLE, False, "failed", False)
        return solution

    start = model.solve(path(1)[0], LOADS)
    monkeypatch.setattr(type(served), "warm_solve", carried_matrix_says_unstable)
    solution = model.solve(path(2)[1], LOADS, guess=start.unknowns)
    assert solution.status is SolveStatus.CONVERGED and solution.converged and solution.stable
    assert solution.strategy.startswith("warm-step-")
