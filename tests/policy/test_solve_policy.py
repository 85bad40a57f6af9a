"""The solve policy (``policy.solve``, run by ``model.solve`` compiled or in the VM): honest failures,
the fallback paths, the cold start and the settings."""

import dataclasses
import json

import casadi as ca
import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.cli import main
from ctr_casadi.codegen.backend import using, vm_library
from ctr_casadi.policy.fallback import unrejected_stages
from ctr_casadi.policy.pieces import _unloaded
from ctr_casadi.policy.ramp import ramp_function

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
    assert warm.strategy == "fast-newton+load-continuation"
    np.testing.assert_allclose(warm.tip_position, cold.tip_position, atol=1e-10)


def test_continuation_off_means_direct_newton_only(table2, demo_actuation, table3_loads):
    model = cc.CosseratModel(table2, steps_per_segment=10,
                             settings=cc.SolverSettings(continuation=False, max_iter=3))
    sol = model.solve(demo_actuation, table3_loads)
    assert sol.strategy in ("fast-newton", "failed")
    assert sol.iterations == 1  # one rootfinder call: no ramp


def test_load_continuation_keeps_point_force_locations(model, demo_actuation):
    """A point force at the robot tip and the same force as a tip force are one problem: the
    continuation must ramp the force, not slide its location in from s = 0."""
    actuation = demo_actuation
    point_loads = cc.Loads(point_forces=[(0.145, (0.6, 0.0, 0.0))])
    tip = model.solve(actuation, cc.Loads(tip_forces={0: (0.6, 0.0, 0.0)}))
    point = model.solve(actuation, point_loads)
    assert tip.converged and point.converged
    np.testing.assert_allclose(point.tip_position, tip.tip_position, atol=1e-12)
    # where the continuation starts: the force zeroed, its location kept (the graph's own rule)
    w = np.asarray(model.encode(actuation, point_loads)[1], dtype=float).ravel()
    start_w = np.asarray(ca_evaluate(_unloaded(model, ca.MX(w)))).ravel()
    forces = model.load_layout.force_mask().astype(bool)
    np.testing.assert_array_equal(start_w, np.where(forces, 0.0, w))
    np.testing.assert_array_equal(start_w, model.unloaded_load_vector(point_loads))
    assert 0.145 in start_w[~forces]


def ca_evaluate(expression):
    """The value of a constant MX expression."""
    return ca.Function("value", [], [expression])()["o0"]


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
        (dict(continuation="no"), "continuation must be True or False"),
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
    assert loaded.strategy == "fast-newton+load-continuation"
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
    count (here: every polish, ``max_polish_distance`` tiny) falls back to the model's own path,
    which costs its own rootfinder calls on top (``iterations``: the solve's rootfinder calls)."""
    def model_with(**settings):
        return TWIN_MODELS[kind](table2, cc.SolverSettings(**settings))

    with using("vm"):
        twin = model_with().solve(actuation, table3_loads)
        own = model_with(coarse_continuation=False).solve(actuation, table3_loads)
        fallback = model_with(max_polish_distance=1e-12).solve(actuation, table3_loads)
    assert twin.converged and own.converged and fallback.converged
    assert twin.strategy == own.strategy == fallback.strategy == "fast-newton+load-continuation"
    np.testing.assert_allclose(twin.tip_position, own.tip_position, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fallback.tip_position, own.tip_position, rtol=0, atol=1e-10)
    # refused: the model's own ramp ran after the twin's ramp and polish (a cold heavy start skips
    # the direct solve, so own = its unloaded solve, stages and final solve)
    assert fallback.iterations == twin.iterations + own.iterations


@pytest.mark.parametrize("steps, expected", [(1, 1), (2, 2), (4, 3), (5, 4), (10, 5)])
def test_unrejected_stages_follow_the_ramps_schedule(table2, demo_actuation, steps, expected):
    """``unrejected_stages`` (the base of ``twin_max_extra_stages``) is the stage count of a load
    ramp that rejects nothing: 4 steps make t = 1/4, 5/8, 1. A light load on the generated ramp
    takes exactly that many (were the schedules to drift apart, the twin's extra attempts would
    be miscounted)."""
    settings = cc.codegen.CodegenSettings(continuation_steps=steps)
    assert unrejected_stages(settings) == expected
    model = cc.CosseratModel(table2, steps_per_segment=4, point_force_slots=0)
    newton = cc.codegen.rootfinder(model, settings)
    ramp = ramp_function(model, settings, cc.codegen.rootfinder(model, settings, max_iter=settings.corrector_max_iter),
                         newton.get_function("jac_g_x"))
    q, w, p = model.encode(demo_actuation, cc.Loads(tip_forces={0: (0.0, 0.01, 0.0)}))
    w_free = np.asarray(_unloaded(model, ca.DM(w))).ravel()
    z_free = newton(np.zeros(model.n_unknowns), q, w_free, p)
    _, reached, solves, *_ = ramp(z_free, q, q, w_free, w, p)
    assert float(reached) == 1.0 and int(solves) == expected


def test_the_solve_follows_the_models_current_settings(table2, table3_loads, demo_actuation):
    # ``model.settings = ...`` (the CLI's idiom) reaches the solve Function, twin and ramp included
    model = cc.CosseratModel(table2, steps_per_segment=8, point_force_slots=0)
    with using("vm"):
        assert vm_library(model).settings.tolerance == 1e-9
        model.settings = cc.SolverSettings(tolerance=1e-7, corrector_max_iter=4)
        library = vm_library(model)
        assert library.settings.tolerance == 1e-7 and library.settings.corrector_max_iter == 4
        sol = model.solve(demo_actuation, table3_loads)
    assert sol.converged and sol.residual_norm <= 1e-7
    no_continuation = cc.CosseratModel(table2, steps_per_segment=8, settings=cc.SolverSettings(continuation=False))
    assert no_continuation.settings.load_continuation_stages == 0


def test_an_all_zero_guess_is_an_ordinary_guess_and_none_the_cold_start(looping_rod, looping_rod_problem):
    """``guess=None`` is the only cold start, on both backends: under the looping rod's large load
    the cold start follows the load (the direct solve is skipped), while an all-zero guess goes
    to direct Newton first, whose looped root the certificate refutes, and is then solved again
    from the cold path (strategy says so)."""
    cold = looping_rod.solve(*looping_rod_problem)
    zeros = looping_rod.solve(*looping_rod_problem, guess=np.zeros(looping_rod.n_unknowns))
    assert cold.converged and cold.strategy == "fast-newton+load-continuation"
    assert zeros.converged and zeros.strategy == "cold-resolve+fast-newton+load-continuation"
    np.testing.assert_allclose(zeros.tip_position, cold.tip_position, rtol=0, atol=1e-12)


def test_a_failed_unloaded_solve_ramps_the_rotations_in_from_the_untwisted_robot():
    """The lab 2-tube robot (inner tube 5 % more curved), PCS order 4, 1 piece per section, at
    alpha = (-1.228, 1.519) rad: direct Newton from zero fails on the unloaded robot, so a solve
    whose unloaded solve is fast_newton alone (``corrector_broyden_iterations=0``) ramps the
    relative rotation in from the untwisted robot (strategy says so) and lands on the root a slow
    reference reaches: tube 2 rotated from alpha_1 in 200 warm-started steps. The default
    unloaded solve (Broyden from the Jacobian at zero) converges there without the rotation ramp,
    to the same root."""
    from pathlib import Path

    lab = cc.Robot.from_file(Path(__file__).resolve().parents[2] / "examples" / "robots" / "lab_2tube.toml")
    inner = dataclasses.replace(lab.tubes[0], precurvature=1.05 * lab.tubes[0].precurvature)
    robot = cc.Robot((inner, lab.tubes[1]))
    model = cc.PCSModel(robot, pieces_per_section=1, order=4, point_force_slots=0,
                        settings=cc.SolverSettings(corrector_broyden_iterations=0))
    alpha, beta = (-1.2281787032278069, 1.519002020124132), (0.13403604498366606, 0.05039652501672214)
    direct = cc.PCSModel(robot, pieces_per_section=1, order=4, point_force_slots=0,
                         settings=cc.SolverSettings(continuation=False))
    assert not direct.solve(cc.Actuation(alpha, beta)).converged  # the case: direct Newton fails
    solution = model.solve(cc.Actuation(alpha, beta))
    assert solution.converged and solution.stable
    assert solution.strategy == "fast-newton+rotation+load-continuation"
    turns = [cc.Actuation((alpha[0], alpha[0] + t * (alpha[1] - alpha[0])), beta) for t in np.linspace(0, 1, 201)]
    slow = cc.follow_path(model, turns, progress=False)
    assert slow.converged and not any(step.snap for step in slow.steps)
    np.testing.assert_allclose(solution.tip_position, slow.steps[-1].solution.tip_position, rtol=0, atol=1e-12)
    default = cc.PCSModel(robot, pieces_per_section=1, order=4, point_force_slots=0)
    broyden = default.solve(cc.Actuation(alpha, beta))
    assert broyden.converged and broyden.stable and broyden.strategy == "fast-newton+load-continuation"
    np.testing.assert_allclose(broyden.tip_position, solution.tip_position, rtol=0, atol=1e-12)
    # the rotation ramp itself with the default (Broyden) corrector: from the untwisted robot's
    # root to the slow path's end, its last stage at exactly q
    settings = cc.codegen.CodegenSettings()
    newton = cc.codegen.rootfinder(default, settings)
    ramp = ramp_function(default, settings, cc.codegen.rootfinder(default, settings, max_iter=settings.corrector_max_iter),
                         newton.get_function("jac_g_x"))
    q, w, p = default.encode(cc.Actuation(alpha, beta))
    q_easy = np.concatenate([[q[0], q[0]], q[2:]])
    z_easy = np.asarray(newton(np.zeros(default.n_unknowns), q_easy, w, p)).ravel()
    z_end, reached, *_ = ramp(z_easy, q_easy, q, w, w, p)
    assert float(reached) == 1.0
    np.testing.assert_allclose(np.asarray(z_end).ravel(), slow.steps[-1].solution.unknowns, rtol=0, atol=1e-8)


def _scaled(loads, t):
    """``loads`` with every force multiplied by t."""
    def times(v):
        return None if v is None else tuple(t * np.asarray(v))
    return cc.Loads(tip_forces={i: times(f) for i, f in loads.tip_forces.items()},
                    distributed_force=times(loads.distributed_force), gravity=times(loads.gravity))


@pytest.mark.parametrize("robot_name, index", [("table5", 1507), ("table5", 1956)])
def test_after_fold_snap_lands_where_a_slow_load_path_lands(robot_name, index):
    """Two of the cold-start study's fold cases (BRANCH_CHANGED there, the default here too):
    with ``after_fold="snap"`` the solve kicks the last root before the fold along the branch's
    tangent, lands on a stable root just past it and follows the rest of the load: SNAPPED,
    certified, with the fold's load fraction. The reference: the load applied in 400 equal
    increments, each a direct Newton solve from the previous root; it jumps at the fold and
    ends on the same root (0 of 12 study fold cases land elsewhere; see docs/solving.md)."""
    from studies.cold_starts.configurations import configurations, study_robots

    robot = study_robots()[robot_name]
    actuation, _, loads = configurations(robot, 5000, 0)[index]
    default = cc.PCSModel(robot.robot, point_force_slots=0)
    snap = cc.PCSModel(robot.robot, point_force_slots=0, settings=cc.SolverSettings(after_fold="snap"))
    direct = cc.PCSModel(robot.robot, point_force_slots=0, settings=cc.SolverSettings(continuation=False))
    assert default.solve(actuation, loads).status is cc.SolveStatus.BRANCH_CHANGED
    snapped = snap.solve(actuation, loads)
    assert snapped.status is cc.SolveStatus.SNAPPED and not snapped.converged
    assert snapped.stable and snapped.certificate_margin > 0 and snapped.strategy.endswith("+snap")
    z, jump = direct.solve(actuation, _scaled(loads, 0.0)).unknowns, None
    for k in range(1, 401):
        step = direct.solve(actuation, _scaled(loads, k / 400), guess=z)
        assert step.converged
        if jump is None and np.max(np.abs(step.unknowns - z)) > 0.2 * (1 + np.max(np.abs(z))):
            jump = k / 400
        z = step.unknowns
    assert jump is not None and abs(snapped.fold_load_fraction - jump) <= 0.005
    np.testing.assert_allclose(snapped.tip_position, step.tip_position, rtol=0, atol=1e-9)


def test_after_fold_is_checked():
    with pytest.raises(ValueError, match="after_fold must be one of"):
        cc.SolverSettings(after_fold="jump")


def test_the_snap_is_the_same_in_c(compiled):
    """The generated C of a snapping model reports status SNAPPED (code 6 in the controller header)
    with the VM's fold fraction and root."""
    from studies.cold_starts.configurations import configurations, study_robots

    robot = study_robots()["table5"]
    actuation, _, loads = configurations(robot, 5000, 0)[1956]
    snap = cc.PCSModel(robot.robot, point_force_slots=0, settings=cc.SolverSettings(after_fold="snap"))
    c = snap.solve(actuation, loads)
    with using("vm"):
        vm = snap.solve(actuation, loads)
    assert c.status is vm.status is cc.SolveStatus.SNAPPED and c.strategy == vm.strategy
    assert c.fold_load_fraction == pytest.approx(vm.fold_load_fraction, abs=1e-12)
    np.testing.assert_allclose(c.tip_position, vm.tip_position, rtol=0, atol=1e-12)
    header = cc.codegen.backend.compiled_library(snap).controller_header.read_text()
    assert "STATUS_SNAPPED 6" in header


def test_a_ramp_out_of_stage_budget_is_no_fold(table2, table3_loads, demo_actuation):
    """Only a ramp whose step fell below ``min_continuation_step`` met a fold: one that ran out of
    stage solves on a smooth branch stays BRANCH_CHANGED under ``after_fold="snap"``, with no fold
    fraction (review finding: it was reported SNAPPED at t = 0.5)."""
    actuation = cc.Actuation((0.0, 0.4, 0.8), (0.12, 0.07, 0.06))
    short = cc.PCSModel(table2, point_force_slots=0, settings=cc.SolverSettings(
        after_fold="snap", max_continuation_solves=2, continuation_steps=1))
    solution = short.solve(actuation, table3_loads)
    assert solution.status is cc.SolveStatus.BRANCH_CHANGED and np.isnan(solution.fold_load_fraction)
    enough = cc.PCSModel(table2, point_force_slots=0, settings=cc.SolverSettings(after_fold="snap"))
    assert enough.solve(actuation, table3_loads).status is cc.SolveStatus.CONVERGED
