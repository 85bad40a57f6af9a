"""The ctypes runtime: metadata and outputs as casadi.external reads them, sparse outputs scattered,
no aliasing, the compiled paths equal to the virtual machine (1e-12), the lazy Solution, the warm
stepper, and one GeneratedModel shared by threads."""

import dataclasses
import pickle
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.analysis.jacobians import tip_jacobians
from ctr_casadi.codegen import CompiledFunction, solve_functions, warm_step_function
from ctr_casadi.models.solution import STATE_FIELDS, LazySolution

STEPS = 4
LOADS = cc.presets.table3_loads()


@pytest.fixture(scope="module")
def model():
    return cc.CosseratModel(cc.presets.table2(), steps_per_segment=STEPS)


@pytest.fixture(scope="module")
def generated(model, tmp_path_factory):
    # The session's build folder: the same library as tests/codegen/test_codegen.py builds.
    return cc.codegen.generate(model, out_dir=tmp_path_factory.getbasetemp() / "ctr_casadi_build")


def path(count):
    """Nearby valid actuations (a controller path)."""
    return [cc.Actuation(alpha=(0.01 * k, 0.4 + 0.01 * k, 0.8), beta=(0.12 - 5e-5 * k, 0.07, 0.06)) for k in range(count)]


def arguments(generated, role, model, actuation, z):
    q, w, p = model.encode(actuation, LOADS)
    names = generated.function(role).name_in()
    values = {"q": q, "w": w, "p": p, "z0": z, "cold_start": 0.0, "z": z, "J0": np.eye(model.n_unknowns)}
    return [values[name] for name in names]


@pytest.mark.parametrize("role", ["solve", "solve_tip", "graph", "jacobians", "warm_step"])
def test_ctypes_reads_what_external_reads(model, generated, role):
    external, compiled = generated.function(role), generated.compiled(role)
    assert isinstance(compiled, CompiledFunction)
    assert (compiled.n_in, compiled.n_out) == (external.n_in(), external.n_out())
    assert compiled.name_in == external.name_in() and compiled.name_out == external.name_out()
    for mine, theirs in zip(compiled.sparsity_in + compiled.sparsity_out,
                            [external.sparsity_in(i) for i in range(external.n_in())]
                            + [external.sparsity_out(i) for i in range(external.n_out())]):
        assert (mine.nrow, mine.ncol, mine.nnz) == (theirs.size1(), theirs.size2(), theirs.nnz())
        np.testing.assert_array_equal(mine.row, theirs.row())
        np.testing.assert_array_equal(mine.colind, theirs.colind())
    # The same C through both doors: bitwise equal outputs (sparse ones scattered, not reshaped).
    z = model.solve(path(1)[0], LOADS).unknowns
    args = arguments(generated, role, model, path(1)[0], z)
    for mine, theirs in zip(compiled(*args), external.call(args)):
        np.testing.assert_array_equal(mine, np.asarray(theirs))


def test_sparse_states_are_scattered(generated):
    states = generated.compiled("solve").sparsity_out[generated.compiled("solve").index_out("states")]
    assert not states.is_dense  # structural zeros: reshaping the nonzeros would be wrong
    values = np.arange(states.nnz, dtype=float) + 1
    dense = states.dense(values)
    assert dense.shape == (states.nrow, states.ncol) and np.count_nonzero(dense) == states.nnz
    np.testing.assert_array_equal(states.nonzeros(dense), values)


def test_outputs_never_alias_inputs(generated):
    workspace = generated.compiled("warm_step").workspace()
    with pytest.raises(ValueError, match="alias"):
        workspace.bind_output("z", workspace.inputs[workspace.function.index_in("z0")])
    buffer = np.zeros(workspace.function.sparsity_out[0].nnz)
    workspace.bind_output("z", buffer)
    with pytest.raises(ValueError, match="alias"):
        workspace.bind_input("z0", buffer)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        workspace.bind_output("z", np.zeros(3))


def test_compiled_equals_the_virtual_machine(model, generated):
    # The generated Functions evaluated by CasADi's VM and by the compiled C through ctypes.
    vm = solve_functions(model, generated.settings)["solve"]
    for actuation in path(3):
        for loads, guess in ((None, None), (LOADS, model.solve(actuation, LOADS).unknowns * (1 + 1e-3))):
            solution = generated.solve(actuation, loads, guess=guess)
            q, w, p = model.encode(actuation, loads)
            z0 = np.zeros(model.n_unknowns) if guess is None else guess
            named = dict(zip(vm.name_out(), vm.call([q, w, p, z0, float(guess is None)])))
            reference = model.solution_from_outputs(named, named["z"], converged=True, residual_norm=0.0,
                                                    iterations=-1)
            assert solution.converged and float(named["converged"]) == 1.0
            for name in ("tip_position", "tip_rotation", "unknowns", *STATE_FIELDS):
                np.testing.assert_allclose(getattr(solution, name), getattr(reference, name), rtol=0, atol=1e-12)
            jac, comp = generated.tip_jacobians(solution)
            vm_jac, vm_comp = tip_jacobians(model, solution)
            np.testing.assert_allclose(jac, vm_jac, rtol=0, atol=1e-12 * np.abs(vm_jac).max())
            np.testing.assert_allclose(comp, vm_comp, rtol=0, atol=1e-12 * np.abs(vm_comp).max())
    tip = generated.solve_tip(q, w, guess=z0)
    np.testing.assert_allclose(tip.tip_position, solution.tip_position, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"q\[0\]: beta must be >= 0"):
        generated.solve_tip(np.array([0, 0, 0, -0.01, 0.07, 0.06]), w)


def test_lazy_solution_is_a_solution(model, generated):
    actuation = path(1)[0]
    solution = generated.solve(actuation, LOADS)
    assert isinstance(solution, cc.Solution) and isinstance(solution, LazySolution)
    assert not solution.states_filled
    assert solution.to_dict()["converged"] is True and not solution.states_filled
    eager = model.solve(actuation, LOADS, guess=solution.unknowns)
    assert solution.tip_error(eager) < 1e-10 and solution.states_filled
    for name in STATE_FIELDS:
        np.testing.assert_allclose(getattr(solution, name), getattr(eager, name), rtol=0, atol=1e-9)
    copy = pickle.loads(pickle.dumps(generated.solve(actuation, LOADS)))
    np.testing.assert_array_equal(copy.backbone, solution.backbone)
    replaced = dataclasses.replace(generated.solve(actuation, LOADS), converged=False)
    assert not replaced.converged
    np.testing.assert_array_equal(replaced.frames, solution.frames)


def test_stepper_carries_z_and_J(model, generated):
    # The stepper's double buffers against a carry loop through the VM warm step.
    vm = warm_step_function(model, generated.settings)
    start = model.solve(path(1)[0], LOADS)
    stepper = generated.stepper(LOADS, guess=start.unknowns)
    z, J = start.unknowns, np.zeros((model.n_unknowns,) * 2)
    stages = []
    for actuation in path(6)[1:]:
        q, w, p = model.encode(actuation, LOADS)
        step = stepper.step(q)
        named = dict(zip(vm.name_out(), (np.asarray(v) for v in vm.call([q, w, p, z, J]))))
        np.testing.assert_allclose(step.z, named["z"].ravel(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(step.jacobian, named["jacobian"], rtol=0, atol=1e-12 * np.abs(named["jacobian"]).max())
        np.testing.assert_allclose(step.tip_position, named["tip_position"].ravel(), rtol=0, atol=1e-12)
        assert step.converged and step.stage == int(named["stage"].ravel()[0])
        stages.append(step.stage)
        z, J = named["z"].ravel(), named["jacobian"]
    assert stages[0] == 1 and set(stages[1:]) == {0}  # J0 = 0 first, then the carried J suffices
    solution = stepper.solution(actuation, LOADS)
    assert isinstance(solution, cc.Solution) and solution.strategy == "warm-step-0"
    reference = model.solve(actuation, LOADS, guess=solution.unknowns)
    np.testing.assert_allclose(solution.backbone, reference.backbone, rtol=0, atol=1e-9)
    stepper.reset(start.unknowns)
    assert stepper.step(model.encode(path(2)[1], LOADS)[0]).stage == 1  # J = 0 again


def run_sequence(generated, model, actuations):
    """Solve, tip Jacobians and a warm path: what one thread of a controller does."""
    stepper = generated.stepper(LOADS)
    rows = []
    for actuation in actuations:
        solution = generated.solve(actuation, LOADS)
        jac, _ = generated.tip_jacobians(solution)
        step = stepper.step(model.encode(actuation, LOADS)[0])
        rows.append(np.concatenate([solution.tip_position, solution.backbone.ravel(), jac.ravel(), step.z]))
    return np.array(rows)


def test_one_generated_model_serves_four_threads(model, generated):
    work = [path(12)[k::4] for k in range(4)]
    sequential = [run_sequence(generated, model, actuations) for actuations in work]
    with ThreadPoolExecutor(max_workers=4) as pool:
        threaded = list(pool.map(lambda actuations: run_sequence(generated, model, actuations), work))
    for a, b in zip(sequential, threaded):
        np.testing.assert_array_equal(a, b)


def test_specialized_library_through_ctypes(model, generated, tmp_path_factory):
    # p embedded: no p input anywhere; the same steps and batch rows as the library with p.
    specialized = cc.codegen.generate(model, out_dir=tmp_path_factory.getbasetemp() / "ctr_casadi_build",
                                      specialize=True)
    assert "p" not in specialized.compiled("warm_step").name_in
    start = model.solve(path(1)[0], LOADS)
    a, b = generated.stepper(LOADS, guess=start.unknowns), specialized.stepper(LOADS, guess=start.unknowns)
    for actuation in path(4)[1:]:
        q = model.encode(actuation, LOADS)[0]
        np.testing.assert_allclose(b.step(q).tip_position, a.step(q).tip_position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.solution().backbone, a.solution().backbone, rtol=0, atol=1e-12)
    Q = np.array([actuation.q for actuation in path(3)])
    rows = [cc.solve_batch(library, Q, LOADS, guesses=start.unknowns) for library in (generated, specialized)]
    np.testing.assert_allclose(rows[1].tip_position, rows[0].tip_position, rtol=0, atol=1e-12)
