"""The vector batch: numpy arrays in and out, the chained warm step in neighbour order equal to
one-by-one solves, per-configuration loads, compiled and VM batches equal, bad rows named."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.apps.batch import ChainSettings, solve_batch
from ctr_casadi.apps.ordering import hilbert_order
from ctr_casadi.description.robot import invalid_actuations

STEPS = 4
TIP_FORCE = 0.005  # [N] light enough for direct Newton from the zero guess (load number < 1)
EXPOSED = np.array([[0.090, 0.160], [0.060, 0.110], [0.030, 0.070]])  # studies.common's ranges [m]


@pytest.fixture(scope="module")
def model():
    return cc.CosseratModel(cc.presets.table2(), steps_per_segment=STEPS)


@pytest.fixture(scope="module")
def chained(model, tmp_path_factory):
    # The session's build folder: the library the benchmark's smoke test uses too.
    return cc.codegen.generate(model, out_dir=tmp_path_factory.getbasetemp() / "ctr_casadi_build",
                               with_batch_chain=True)


def configurations(count: int, seed: int, robot) -> np.ndarray:
    """(count, 6) random valid actuations [alpha | beta] of the Table 2 robot, drawn as arrays."""
    rng = np.random.default_rng(seed)
    lengths = np.array([tube.length for tube in robot.tubes])
    draws = 20 * count  # about a fifth of the draws are valid
    Q = np.hstack([rng.uniform(-np.pi, np.pi, (draws, 3)), lengths - rng.uniform(EXPOSED[:, 0], EXPOSED[:, 1], (draws, 3))])
    Q = Q[~invalid_actuations(Q, robot)][:count]
    assert len(Q) == count
    return np.ascontiguousarray(Q)


def tip_load(force=TIP_FORCE) -> cc.Loads:
    return cc.Loads(tip_forces={0: (0.0, -force, 0.0)})


def assert_same_roots(batch, reference):
    """Same converged rows, tips within the tolerance-level agreement of two iterations (1e-9 m)."""
    np.testing.assert_array_equal(batch.converged, reference.converged)
    assert batch.converged.all()
    np.testing.assert_allclose(batch.tip_position, reference.tip_position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(batch.tip_rotation, reference.tip_rotation, rtol=0, atol=1e-8)
    assert (batch.residual_norm <= 1e-9).all()


def test_a_plain_model_batches_through_its_compiled_library(model, chained):
    # Where the compiled backend runs, solve_batch(ShapeModel) uses the model's library (here the
    # one the backend is told to serve, so nothing is built); with settings, or in the VM, the map.
    Q = configurations(20, 4, model.robot)
    try:
        cc.codegen.backend.use_library(model, chained)
        with cc.codegen.backend.using("c"):
            compiled = solve_batch(model, Q, tip_load())
            mapped = solve_batch(model, Q, tip_load(), settings=cc.codegen.CodegenSettings())
        vm = solve_batch(model, Q, tip_load())
    finally:
        cc.codegen.backend.use_library(model, None)
    assert compiled.method == "chain" and mapped.method == "map" and vm.method == "map"
    assert_same_roots(compiled, vm)


def test_chain_equals_one_by_one_solves(model, chained):
    # 2 chunks of 300 rows: a full block of 256 and a partial one each.
    assert chained.compiled("batch_chain").sparsity_in[0].ncol == 256
    Q = configurations(600, 1, model.robot)
    result = solve_batch(chained, Q, tip_load(), threads=2)
    assert result.method == "chain" and len(result) == 600
    assert result.unknowns.shape == (600, model.n_unknowns) and result.tip_position.shape == (600, 3)
    assert result.tip_rotation.shape == (600, 3, 3) and result.stage.shape == (600,)
    assert set(result.stage) <= {0, 1, 2, 3} and (result.stage == 0).any()
    # One by one: the generated solve from the zero guess, the same C as GeneratedModel.solve.
    one_by_one = solve_batch(chained, Q, tip_load(), guesses=np.zeros(model.n_unknowns))
    assert one_by_one.method == "guesses" and (one_by_one.stage == -1).all()
    assert_same_roots(result, one_by_one)
    for k in (0, 299, 599):
        single = chained.solve(cc.Actuation.from_q(Q[k]), tip_load())
        np.testing.assert_array_equal(single.tip_position, one_by_one.tip_position[k])
        python = model.solve(cc.Actuation.from_q(Q[k]), tip_load())
        np.testing.assert_allclose(result.tip_position[k], python.tip_position, rtol=0, atol=1e-9)
    # Another cut into chunks starts other rows cold: the same roots.
    assert_same_roots(solve_batch(chained, Q, tip_load(), threads=3), result)


def test_per_configuration_loads(model, chained):
    Q = configurations(300, 2, model.robot)  # one thread: a full block of 256 rows, then 44
    rng = np.random.default_rng(3)
    forces = rng.uniform(-TIP_FORCE, TIP_FORCE, (300, 3)) / np.sqrt(3)
    load_list = [cc.Loads(tip_forces={0: tuple(f)}) for f in forces]
    W = np.array([model.load_layout.encode(load) for load in load_list])
    result = solve_batch(chained, Q, W, threads=1)
    assert result.method == "chain"
    one_by_one = solve_batch(chained, Q, W, guesses=np.zeros(model.n_unknowns))
    assert_same_roots(result, one_by_one)
    listed = solve_batch(chained, [cc.Actuation.from_q(q) for q in Q], load_list, threads=1)
    np.testing.assert_array_equal(listed.tip_position, result.tip_position)
    # The same loads for all rows is not the same batch.
    assert np.abs(solve_batch(chained, Q, W[0], threads=1).tip_position - result.tip_position).max() > 1e-6


def test_rows_under_large_loads_are_solved_cold(model, chained):
    # The Table 3 forces (load number ~50): a neighbour's start may reach another equilibrium,
    # so these rows are not chained but solved as GeneratedModel.solve solves them.
    Q = configurations(32, 8, model.robot)
    loads = cc.presets.table3_loads()
    assert min(model.load_number(cc.Actuation.from_q(q), loads) for q in Q) > ChainSettings().max_load_number
    result = solve_batch(chained, Q, loads)
    assert result.method == "chain" and (result.stage == -1).all() and result.timings["not_chained"] == 32
    w = model.load_layout.encode(loads)
    one_by_one = [chained.solve_tip(q, w) for q in Q]  # cold starts (no guess), row by row
    np.testing.assert_array_equal(result.tip_position, np.array([row.tip_position for row in one_by_one]))
    np.testing.assert_array_equal(result.converged, np.array([row.converged for row in one_by_one]))
    assert result.converged.all()
    # The risk that max_load_number guards against: chained anyway, every row converges from its
    # neighbour's root, and some land on another equilibrium than their cold solve (measured:
    # 2 of these 32 rows, 55 and 123 mm away), reported converged all the same.
    forced = solve_batch(chained, Q, loads, chain=ChainSettings(max_load_number=float("inf")))
    assert (forced.stage >= 0).all() and forced.converged.all()
    gap = np.linalg.norm(forced.tip_position - result.tip_position, axis=1)
    elsewhere = gap > 1e-2
    assert 1 <= elsewhere.sum() < len(Q), gap
    assert (gap[~elsewhere] <= 1e-9).all()  # the other rows: the cold solves' roots


def test_compiled_and_vm_batches_agree(model, chained):
    # From the same guesses both run the same fast_newton iterates: VM map vs compiled solve_tip.
    Q = configurations(6, 4, model.robot)
    guesses = solve_batch(chained, Q, tip_load()).unknowns * (1 + 1e-3)
    vm = solve_batch(model, Q, tip_load(), guesses=guesses)
    compiled = solve_batch(chained, Q, tip_load(), guesses=guesses)
    assert vm.method == "map" and compiled.method == "guesses"
    assert vm.converged.all() and compiled.converged.all()
    for name in ("unknowns", "tip_position", "tip_rotation"):
        np.testing.assert_allclose(getattr(compiled, name), getattr(vm, name), rtol=0, atol=1e-12)


def test_hilbert_order_visits_neighbours(model):
    Q = configurations(2000, 5, model.robot)
    order = hilbert_order(Q)
    np.testing.assert_array_equal(np.sort(order), np.arange(len(Q)))
    span = Q.max(axis=0) - Q.min(axis=0)
    step = lambda X: np.linalg.norm(np.diff(X / span, axis=0), axis=1).mean()
    assert step(Q[order]) < 0.5 * step(Q)


def bad(Q, row, column, value):
    Q = Q.copy()
    Q[row, column] = value
    return Q


@pytest.mark.parametrize("change, message", [
    ((2, 3, -0.01), r"actuations\[2\]: beta must be >= 0"),
    ((1, 4, 0.2), r"actuations\[1\]: beta must be non-increasing"),
    ((3, 5, 0.02), r"actuations\[3\]: tube tips must be non-increasing"),
    ((0, 1, np.nan), r"actuations\[0\]: alpha\[1\] must be finite"),
])
def test_bad_rows_are_named(model, chained, change, message):
    Q = configurations(5, 6, model.robot)
    with pytest.raises(ValueError, match=message):
        solve_batch(chained, bad(Q, *change))
    with pytest.raises(ValueError, match=message):
        solve_batch(model, bad(Q, *change))


def test_bad_batch_arrays(model, chained):
    Q = configurations(5, 7, model.robot)
    lengths = [tube.length for tube in model.robot.tubes]
    behind = bad(bad(bad(Q, 4, 3, lengths[0] + 0.001), 4, 4, lengths[1] + 0.001), 4, 5, lengths[2] + 0.001)
    with pytest.raises(ValueError, match=r"actuations\[4\]: .*must lie beyond the base plate"):
        solve_batch(chained, behind)
    with pytest.raises(ValueError, match=r"actuations must be a \(K, 6\) array"):
        solve_batch(chained, Q[:, :5])
    with pytest.raises(ValueError, match="at least one"):
        solve_batch(chained, np.zeros((0, 6)))
    W = np.tile(model.load_layout.encode(tip_load()), (5, 1))
    with pytest.raises(ValueError, match=r"loads must have shape \(26,\) or \(5, 26\)"):
        solve_batch(chained, Q, W[:3])
    with pytest.raises(ValueError, match=r"loads\[2\] must be finite"):
        solve_batch(chained, Q, bad(W, 2, 0, np.inf))
    with pytest.raises(ValueError, match=r"loads\[1\]: point-force slot 0 is at s = 0.5 m"):
        solve_batch(chained, Q, bad(W, 1, model.load_layout.slot_position(0), 0.5))
    many = cc.Loads(point_forces=[(0.01, (0.0, 0.0, 0.0))] * (model.point_force_slots + 1))
    with pytest.raises(ValueError, match=r"loads\[3\]: point_forces has 3 entries"):
        solve_batch(chained, Q, [None, None, None, many, None])
    with pytest.raises(ValueError, match="guesses"):
        solve_batch(chained, Q, guesses=np.zeros((2, model.n_unknowns)))
    with pytest.raises(ValueError, match="order"):
        solve_batch(chained, Q, chain=ChainSettings(order="random"))
    with pytest.raises(ValueError, match="max_load_number"):
        ChainSettings(max_load_number=-1.0)
    with pytest.raises(ValueError, match="weights"):
        solve_batch(chained, Q, weights=[1, 2, 3])
