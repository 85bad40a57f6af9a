"""Newton with continuation: honest failures, the fallback paths and the settings."""

import json

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.cli import main
from ctr_casadi.codegen.backend import using

from ..conftest import COLD_HEAVY_ACTUATIONS


@pytest.fixture(scope="module")
def model(table2):
    return cc.CosseratModel(table2, steps_per_segment=20)


def test_a_poor_warm_guess_falls_back_to_a_cold_continuation(model, demo_actuation):
    actuation = demo_actuation
    other = model.solve(actuation, cc.Loads(tip_forces={0: (0.0, 1.0, 0.0)}))
    assert other.converged
    loads = cc.Loads(tip_forces={0: (1.0, 0.0, 0.0)})
    warm = model.solve(actuation, loads, guess=other.unknowns)
    cold = model.solve(actuation, loads)
    assert warm.converged and cold.converged
    assert warm.strategy == "load-continuation"
    np.testing.assert_allclose(warm.tip_position, cold.tip_position, atol=1e-10)


def test_continuation_off_means_direct_newton_only(table2, demo_actuation, table3_loads):
    model = cc.CosseratModel(table2, steps_per_segment=10,
                             settings=cc.SolverSettings(continuation=False, max_iter=3))
    sol = model.solve(demo_actuation, table3_loads)
    assert sol.strategy in ("newton", "failed")
    assert sol.iterations <= 3


def test_load_continuation_keeps_point_force_locations(model, demo_actuation):
    """A point force at the robot tip and the same force as a tip force are one problem: the
    continuation must ramp the force, not slide its location in from s = 0."""
    actuation = demo_actuation
    point_loads = cc.Loads(point_forces=[(0.145, (0.6, 0.0, 0.0))])
    tip = model.solve(actuation, cc.Loads(tip_forces={0: (0.6, 0.0, 0.0)}))
    point = model.solve(actuation, point_loads)
    assert tip.converged and point.converged
    np.testing.assert_allclose(point.tip_position, tip.tip_position, atol=1e-12)
    # where the continuation starts: the force zeroed, its location kept. (The iteration counts of
    # the two solves are no test of this: a rejected first stage diverges to NaN in one and stops
    # at the iteration cap in the other, on rounding, with the same stages accepted.)
    w = model.encode(actuation, point_loads)[1]
    starts = []
    twin_solver = model.solver.continuation_solver
    follow = twin_solver._continue
    twin_solver._continue = lambda z, start, end, p_: starts.append(start) or follow(z, start, end, p_)
    try:
        assert model.solve(actuation, point_loads).converged
    finally:
        twin_solver._continue = follow
    forces = model.load_layout.force_mask().astype(bool)
    ((_, start_w),) = starts
    np.testing.assert_array_equal(start_w, np.where(forces, 0.0, np.asarray(w, dtype=float).ravel()))
    assert 0.145 in start_w[~forces]


def test_a_failed_solve_returns_a_finite_shape_and_strict_json(model, capsys, demo_actuation):
    sol = model.solve(demo_actuation, cc.Loads(tip_forces={0: (5.0, 0.0, 0.0)}))
    assert not sol.converged and sol.strategy == "failed"
    assert np.isfinite(sol.residual_norm) and sol.residual_norm > model.settings.tolerance
    assert np.all(np.isfinite(sol.backbone)) and np.all(np.isfinite(sol.unknowns))
    argv = ["solve", "--alpha", "0", "1.5708", "3.1416", "--beta", "0.12", "0.07", "0.06",
            "--tip-force", "0", "5", "0", "0", "--json", "--steps", "10"]
    assert main(argv) == 1
    out = json.loads(capsys.readouterr().out)  # strict: no NaN/Infinity tokens
    assert out["converged"] is False


def test_load_number(table2, demo_actuation):
    model = cc.CosseratModel(table2, steps_per_segment=5)
    actuation = demo_actuation
    assert model.load_number(actuation, None) == 0.0
    # A force at s = 0 acts on the base plate: it bends nothing.
    assert model.load_number(actuation, cc.Loads(point_forces=[(0.0, (1.0, 0, 0))])) == 0.0
    ei = table2.tubes[0].bending_stiffness
    assert model.load_number(actuation, cc.Loads(tip_forces={0: (0.3, 0.4, 0)})) == pytest.approx(0.5 * 0.145**2 / ei)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(tolerance="x"), "tolerance must be a number"),
        (dict(tolerance=0.0), "tolerance must be a positive"),
        (dict(max_iter=None), "max_iter must be an integer"),
        (dict(max_iter=0), "max_iter must be an integer >= 1"),
        (dict(line_search="no"), "line_search must be True or False"),
        (dict(cold_start_load_number=-1.0), "cold_start_load_number must be >= 0"),
    ],
)
def test_invalid_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        cc.SolverSettings(**kwargs)


def test_load_continuation_through_a_fast_stretch_of_the_path(table5):
    """Table 5 robot at 140 deg relative rotation under a 5 g tip weight: the torsions change fast
    partway through the load ramp (a near-fold). A secant-distance acceptance test once stalled
    there; the continuation must get through and stay on the branch of the unloaded robot."""
    model = cc.CosseratModel(table5, steps_per_segment=20)
    actuation = cc.Actuation((2.443460952792061, 0.0), (0.165, 0.105))
    unloaded = model.solve(actuation)
    loaded = model.solve(actuation, cc.Loads(tip_forces={0: (0.0, -0.005 * 9.81, 0.0)}))
    assert unloaded.converged and loaded.converged
    assert loaded.strategy == "load-continuation"
    assert model.stability(loaded)[1] == model.stability(unloaded)[1]


TWIN_MODELS = {  # a model with a coarse twin: Cosserat-8 (twin: 2 RK4 steps), PCS o2/5 (twin: o2/2, opt-in)
    "cosserat": lambda robot, settings: cc.CosseratModel(robot, steps_per_segment=8, point_force_slots=0,
                                                         settings=settings),
    "pcs": lambda robot, settings: cc.PCSModel(robot, pieces_per_section=5, order=2, point_force_slots=0,
                                               coarse_twin=True, settings=settings),
}


@pytest.mark.parametrize("kind", TWIN_MODELS)
@pytest.mark.parametrize("actuation", COLD_HEAVY_ACTUATIONS)
def test_the_coarse_twin_continuation_lands_on_the_models_own_root(table2, table3_loads, actuation, kind):
    """A cold solve under the Table 3 forces follows the load on the coarse twin and polishes on
    the model: the same root as following the load on the model itself; a polish that does not
    count (here: every polish, ``max_polish_distance`` tiny) falls back to the model's own path."""
    def model_with(**settings):
        return TWIN_MODELS[kind](table2, cc.SolverSettings(**settings))
    def solved_counting_paths(model):
        """The cold solve, and how often the load was followed on the twin / on the model."""
        paths = {"twin": 0, "model": 0}
        for label, solver in (("twin", model.solver.continuation_solver), ("model", model.solver)):
            def counted(*args, follow=solver._continue, label=label):
                paths[label] += 1
                return follow(*args)
            solver._continue = counted
        return model.solve(actuation, table3_loads), paths

    with using("vm"):
        twin, twin_paths = solved_counting_paths(model_with())
        own = model_with(coarse_continuation=False).solve(actuation, table3_loads)
        fallback, fallback_paths = solved_counting_paths(model_with(max_polish_distance=1e-12))
    assert twin.converged and own.converged and fallback.converged
    assert twin.strategy == own.strategy == fallback.strategy == "load-continuation"
    np.testing.assert_allclose(twin.tip_position, own.tip_position, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fallback.tip_position, own.tip_position, rtol=0, atol=1e-10)
    assert twin_paths == {"twin": 1, "model": 0}  # the twin's polish counted
    assert fallback_paths == {"twin": 1, "model": 1}  # refused: the model's own path ran after it


def test_the_coarse_twin_solves_under_the_models_current_settings(table2, table3_loads):
    # ``model.settings = ...; model._solver = None`` (the CLI's idiom) must reach the twin's solver too
    model = cc.CosseratModel(table2, steps_per_segment=8, point_force_slots=0)
    model.settings = cc.SolverSettings(tolerance=1e-7, corrector_max_iter=4)
    model._solver = None
    twin_solver = model.solver.continuation_solver
    assert twin_solver.settings.tolerance == 1e-7 and twin_solver.settings.corrector_max_iter == 4
    assert not twin_solver.settings.coarse_continuation
    no_continuation = cc.CosseratModel(table2, steps_per_segment=8, settings=cc.SolverSettings(continuation=False))
    assert no_continuation.solver.continuation_solver is None
