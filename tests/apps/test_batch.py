"""Batches: the mapped solve equals one-by-one solves, in the virtual machine and in C."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen.backend import using

STEPS = 4


@pytest.fixture(scope="module")
def model(table2):
    return cc.CosseratModel(table2, steps_per_segment=STEPS)


@pytest.fixture(scope="module")
def path(model, table3_loads):
    """Nearby actuations and their Python solutions under the Table 3 loads."""
    actuations = [
        cc.Actuation(alpha=(0.01 * k, 0.4 + 0.01 * k, 0.8), beta=(0.12 - 5e-5 * k, 0.07, 0.06)) for k in range(7)
    ]
    solutions = [model.solve(a, table3_loads) for a in actuations]
    assert all(s.converged for s in solutions)
    return actuations, solutions


def check_against(result, model, actuations, guesses):
    """Each row equals the Python solve from the same guess (same Newton iterates)."""
    assert result.converged.all()
    assert (result.residual_norm <= 1e-9).all()
    for k, (actuation, guess) in enumerate(zip(actuations, guesses)):
        solution = model.solve(actuation, cc.presets.table3_loads(), guess=guess)
        assert solution.strategy == "fast-newton"
        np.testing.assert_allclose(result.tip_position[k], solution.tip_position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.tip_rotation[k], solution.tip_rotation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.unknowns[k], solution.unknowns, rtol=0, atol=1e-11)


def test_batch_equals_single_solves(model, path, table3_loads):
    actuations, solutions = path
    # Warm: each configuration guessed from its neighbour's solution.
    guesses = np.array([solutions[max(k - 1, 0)].unknowns for k in range(len(solutions))])
    result = cc.solve_batch(model, actuations, table3_loads, guesses=guesses)
    assert result.unknowns.shape == (7, model.n_unknowns)
    assert result.tip_position.shape == (7, 3) and result.tip_rotation.shape == (7, 3, 3)
    check_against(result, model, actuations, guesses)


def test_generated_batch_equals_single_solves(model, path, build_dir, table3_loads):
    generated = cc.codegen.generate(model, out_dir=build_dir)
    actuations, solutions = path
    guesses = np.array([solutions[max(k - 1, 0)].unknowns for k in range(len(solutions))])
    loads = [table3_loads] * len(actuations)  # one Loads per configuration
    check_against(cc.solve_batch(generated, actuations, loads, guesses=guesses, threads=2), model, actuations, guesses)


def test_batch_reports_each_failure(model, path, table3_loads):
    actuations, solutions = path
    # Cold plain Newton under load fails (Python needs continuation); unloaded it converges.
    plain = cc.codegen.CodegenSettings(continuation=False)
    result = cc.solve_batch(model, actuations[:2] + [actuations[0]], [table3_loads] * 2 + [None],
                            settings=plain)
    assert not result.converged[0] and not result.converged[1]
    assert result.converged[2]
    assert np.isinf(result.residual_norm[0]) or result.residual_norm[0] > 1e-9


def test_bad_batch_inputs(model, path):
    actuations, _ = path
    with pytest.raises(ValueError, match="actuations"):
        cc.solve_batch(model, [])
    with pytest.raises(ValueError, match="loads"):
        cc.solve_batch(model, actuations, [None])
    with pytest.raises(ValueError, match="guesses"):
        cc.solve_batch(model, actuations, guesses=np.zeros((2, model.n_unknowns)))
    with pytest.raises(ValueError, match=r"actuations\[1\]"):
        cc.solve_batch(model, [actuations[0], cc.Actuation(alpha=(0, 0, 0), beta=(0.05, 0.07, 0.06))])
    with pytest.raises(ValueError, match="threads"):
        cc.solve_batch(model, actuations, threads=0)
    with pytest.raises(ValueError, match="model"):
        cc.solve_batch("cosserat", actuations)


def test_mapped_solve_is_cached_per_settings(table2, table3_loads):
    """A strict call after a default one must not reuse the default settings' map
    (every solve Function of a model has the same name)."""
    model = cc.CosseratModel(table2, steps_per_segment=STEPS)
    actuations = [cc.Actuation(alpha=(0.0, 0.4, 0.8), beta=(0.12, 0.07, 0.06))] * 2
    strict = cc.codegen.CodegenSettings(max_iter=1, continuation=False)
    fresh = cc.solve_batch(model, actuations, table3_loads, settings=strict)
    assert not fresh.converged.any()
    assert cc.solve_batch(model, actuations, table3_loads).converged.all()
    again = cc.solve_batch(model, actuations, table3_loads, settings=strict)
    np.testing.assert_array_equal(again.converged, fresh.converged)
    np.testing.assert_array_equal(again.status, fresh.status)
    assert (again.status == int(cc.SolveStatus.ITERATION_LIMIT)).all()


def test_batch_rows_carry_the_status(model, path, table3_loads):
    actuations, _ = path
    result = cc.solve_batch(model, actuations[:2], table3_loads)
    assert result.status.dtype.kind == "i" and (result.status == int(cc.SolveStatus.CONVERGED)).all()
    assert (result.invalid_input_bits == 0).all() and result.converged.all()


def test_a_vm_batch_follows_the_models_own_settings(table2, table3_loads):
    """A plain model's batch in the VM solves by ``model.settings``: one Newton iteration and no
    ramp cannot reach the Table 3 shapes, which the default policy does."""
    actuations = [cc.Actuation((0.0, 0.4, 0.8), (0.12, 0.07, 0.06)), cc.Actuation((0.3, 0.1, -0.5), (0.11, 0.07, 0.05))]
    impatient = cc.PCSModel(table2, settings=cc.SolverSettings(max_iter=1, continuation=False))
    with using("vm"):
        assert not cc.solve_batch(impatient, actuations, table3_loads).converged.any()
        assert cc.solve_batch(cc.PCSModel(table2), actuations, table3_loads).converged.all()
