"""The cold-start study (``python -m studies.cold_starts.run``): its --quick run, and the checks
that turn a converged solve into a failure (a root the stability certificate refutes, another
branch than the fine load path, a det sign other than the unloaded robot's)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen.backend import solve_without_cold_resolve, using
from studies.cold_starts import checks, run
from studies.cold_starts.configurations import LOAD_CASES, configurations, study_robots
from studies.common import read_csv

pytestmark = pytest.mark.slow

#: What a row's outcome may be: "ok", a SolveStatus name, or one of the study's own checks.
OUTCOMES = {"ok", "CONVERGED", "ITERATION_LIMIT", "NON_FINITE", "UNSTABLE", "BRANCH_CHANGED", "INVALID_INPUT",
            "UNSTABLE_BY_CERTIFICATE", "UNSTABLE_BY_DET", "OFF_PATH"}


def test_quick_run(tmp_path):
    out = tmp_path / run.NAME
    summary = run.main(["--quick", "--output", str(out), "--no-progress"])
    for name in ("configurations.csv", "cold_starts.md", "walks.csv", "summary.json"):
        assert (out / name).exists(), name
    assert not (out / "configurations.partial.csv").exists()  # removed once configurations.csv is written
    rows = read_csv(out / "configurations.csv")
    assert {(r["robot"], r["model"]) for r in rows} == {(r, m) for r in ("table2", "table5") for m in ("pcs", "cosserat")}
    assert {r["load_case"] for r in rows} == set(LOAD_CASES)
    for row in rows:  # every solve is classified, every failure by a status or a named check
        assert row["python_outcome"] in OUTCOMES - {"CONVERGED"} and row["c_outcome"] in OUTCOMES - {"CONVERGED"}
        assert row["fine_path"] in {"ok", "unloaded-failed", "step-failed", "re-solved", "fold"}
    # The quick run's configurations (seeded) are all solved on their load path, in Python and in C
    # (measured: 26 of 26 "ok" on both); a failure class showing up here is a change to look at.
    assert len(rows) == 26
    assert [(r["python_outcome"], r["c_outcome"]) for r in rows] == [("ok", "ok")] * len(rows)
    # ... and every root is certified by the certificate, the C root (judged in C by the det sign
    # alone) as the Python one, with the same margin (measured: 26 of 26 certified on both sides)
    for row in rows:
        assert row["python_certificate"] in checks.VERDICTS and row["c_certificate"] in checks.VERDICTS
        assert (row["python_certificate"], row["c_certificate"]) == ("certified", "certified")
        assert row["python_judged_status"] == row["c_judged_status"] == "CONVERGED"
        assert float(row["c_certificate_margin"]) == pytest.approx(float(row["python_certificate_margin"]), rel=1e-6)
        assert float(row["python_certificate_margin"]) > 0
    for entry in summary["table"]:
        assert entry["configurations"] == summary["counts_per_robot"][entry["model"]] >= 3
        assert entry["python_certified_percent"] == entry["c_certified_percent"] == 100.0
        assert entry["python_refuted"] == entry["c_refuted"] == entry["c_inconclusive"] == 0
        assert entry["judged_status_agreement_percent"] == entry["certificate_agreement_percent"] == 100.0
        # both converged everywhere, to the same root: Python and C solved the same graph
        assert entry["both_converged"] == entry["configurations"]
        assert entry["max_tip_python_c_m"] <= 1e-9
    assert len(summary["walks"]) == 2
    for walk in summary["walks"]:
        # every step converged or was flagged, and no branch switch went unflagged
        assert walk["converged_steps"] + walk["failed_steps"] == walk["steps"]
        assert walk["failed_steps"] <= walk["flagged_steps"]
        assert walk["silent_branch_switches"] == 0


@pytest.fixture(scope="module")
def table5_case():
    robot = study_robots()["table5"]
    model = cc.PCSModel(robot.robot, point_force_slots=0)
    actuation, _, loads = configurations(robot, 1, seed=3)[0]
    return model, actuation, loads


def test_a_converged_solve_elsewhere_than_the_fine_path_is_a_failure(table5_case):
    model, actuation, loads = table5_case
    solution = model.solve(actuation, loads)
    assert checks.status_name(solution) == "CONVERGED"
    q, w, p = model.encode(actuation, loads)
    sign = checks.det_sign(model.shooting_jacobian_function(solution.unknowns, q, w, p))
    on_path = checks.FinePath("ok", solution.tip_position.copy(), sign)
    assert checks.outcome(solution, model, on_path) == "ok"
    moved = checks.FinePath("ok", solution.tip_position + [0.0, 0.0, 2 * checks.BRANCH_TOLERANCE], sign)
    assert checks.outcome(solution, model, moved) == "OFF_PATH"
    assert checks.outcome(solution, model, checks.FinePath("ok", solution.tip_position.copy(), -sign)) == "UNSTABLE_BY_DET"
    # an undecided fine path judges nothing but the det sign
    assert checks.outcome(solution, model, checks.FinePath("fold", sign=sign)) == "ok"


def test_a_converged_root_the_certificate_refutes_is_a_failure(looping_rod, looping_rod_problem):
    """Issue 20's rod: the looped root is what the generated C reports CONVERGED (its det sign is
    the unloaded rod's, the C's only test); the study certifies it in Python with the model's
    certificate and calls it UNSTABLE_BY_CERTIFICATE, status UNSTABLE, as the Python solve does.
    The load-path root is certified and ok."""
    rod, problem = looping_rod, looping_rod_problem
    with using("vm"):  # the guessed solve's own answer (before model.solve's cold re-solve) ...
        looped = solve_without_cold_resolve(rod, *problem, 1e-9 * np.ones(rod.n_unknowns))
        cold = rod.solve(*problem)
    assert checks.status_name(looped) == "UNSTABLE" and checks.status_name(cold) == "CONVERGED"
    # ... as the C reports it: CONVERGED, stable by the det sign
    as_c = dataclasses.replace(looped, status=cc.SolveStatus.CONVERGED, converged=True, stable=True)
    q, w, p = rod.encode(*problem)
    sign = checks.det_sign(rod.shooting_jacobian_function(cold.unknowns, q, w, p))
    assert checks.det_sign(rod.shooting_jacobian_function(as_c.unknowns, q, w, p)) == sign  # the det test passes it
    verdict, margin, failure = checks.certificate_verdict(rod, as_c)
    assert verdict == "refuted" and margin <= 0 and "conjugate point at s = 67.500 mm" in failure
    assert checks.judged_status(as_c, verdict) == checks.status_name(looped) == "UNSTABLE"
    assert checks.outcome(as_c, rod, checks.FinePath("fold", sign=sign)) == "UNSTABLE_BY_CERTIFICATE"
    assert checks.certificate_verdict(rod, looped)[0] == "refuted"  # the Python side's UNSTABLE root too
    verdict, margin, _ = checks.certificate_verdict(rod, cold)
    assert verdict == "certified" and margin > 0 and checks.judged_status(cold, verdict) == "CONVERGED"
    assert checks.outcome(cold, rod, checks.FinePath("ok", cold.tip_position.copy(), sign), verdict) == "ok"


def test_an_inconclusive_certificate_is_judged_by_the_det_sign():
    """PCS with 1 piece per section (Table 2, configuration 0): the nodes are too coarse for the
    certificate's eigenvalue count; the root is counted "inconclusive", not refuted, and a
    CONVERGED solve with the stable det sign is ok."""
    robot = study_robots()["table2"]
    model = cc.PCSModel(robot.robot, pieces_per_section=1, point_force_slots=0)
    actuation, _, loads = configurations(robot, 1, seed=0)[0]
    with using("vm"):
        solution = model.solve(actuation, loads)
    verdict, margin, failure = checks.certificate_verdict(model, solution)
    assert verdict == "inconclusive" and np.isnan(margin) and "too coarsely sampled" in failure
    assert checks.judged_status(solution, verdict) == "CONVERGED"
    q, w, p = model.encode(actuation, loads)
    sign = checks.det_sign(model.shooting_jacobian_function(solution.unknowns, q, w, p))
    assert checks.outcome(solution, model, checks.FinePath("fold", sign=sign), verdict) == "ok"


def test_failures_are_classified_by_status(table5_case):
    model, actuation, loads = table5_case
    strict = cc.PCSModel(model.robot, point_force_slots=0, settings=cc.SolverSettings(max_iter=1, continuation=False))
    failed = strict.solve(actuation, loads)
    assert not failed.converged
    assert checks.status_name(failed) in {"ITERATION_LIMIT", "NON_FINITE"}
    assert checks.outcome(failed, model, checks.FinePath("fold")) == checks.status_name(failed)
    verdict, margin, failure = checks.certificate_verdict(model, failed)  # no root: nothing to certify
    assert (verdict, failure) == ("", "") and np.isnan(margin)


def test_configurations_are_valid_and_reproducible():
    for robot in study_robots().values():
        drawn = configurations(robot, 12, seed=5)
        assert [c[0] for c in drawn] == [c[0] for c in configurations(robot, 12, seed=5)]
        for actuation, case, loads in drawn:
            actuation.validate_for(robot.robot)
            loads.validate_for(robot.robot, actuation)
            assert (loads.gravity is not None, loads.distributed_force is not None) == LOAD_CASES[case]
            assert len(loads.tip_forces) == robot.robot.n_tubes
        assert np.ptp([a.alpha[0] for a, _, _ in drawn]) > 1.0


@pytest.mark.parametrize("index", [71, 306])
def test_generated_cold_solve_follows_the_load_path(index):
    """Two configurations (Table 2, PCS) where the generated load ramp used to accept a stage that
    jumped across two folds onto another stable branch (same det sign), 32 and 14 mm away: the
    corrector-distance rule of the continuation rejects such a stage. Where the 400-step load
    path decides (71), both solves land at its end; where it does not (306: the slow path meets
    an unstable stage itself), the generated solve lands where the Python solve does."""
    robot = study_robots()["table2"]
    actuation, _, loads = configurations(robot, 5000, seed=0)[index]
    model, generated = run.model_pair("table2", "pcs", 40)
    fine = checks.fine_load_path(model, generated, actuation, loads)
    python, c = model.solve(actuation, loads), generated.solve(actuation, loads)
    assert checks.outcome(python, model, fine) == "ok"
    assert checks.outcome(c, model, fine) == "ok"
    if not fine.decided:
        np.testing.assert_allclose(c.tip_position, python.tip_position, rtol=0, atol=1e-9)


def test_a_twin_ramp_past_a_near_fork_does_not_count():
    """Configuration 71 (Table 2, PCS order 2 / 5): the load path passes a near-fork at about 30 %
    of the load (stability margin 0.07 on the model, 0.03 on its order 2 / 2 coarse twin), and the
    twin takes the other side: its root, polished on the model, is a stable certified equilibrium
    32 mm off the model's load path. Its ramp took 20 stage attempts more than a smooth one, so
    under ``twin_max_extra_stages`` (4) the polish does not count and the model's own ramp
    decides: on the path. Without the rule: OFF_PATH (what the cold-start study counted 3 of in
    10 000 configurations)."""
    robot = study_robots()["table2"]
    actuation, _, loads = configurations(robot, 5000, seed=0)[71]
    model, generated = run.model_pair("table2", "pcs", 40)
    fine = checks.fine_load_path(model, generated, actuation, loads)
    assert fine.decided

    def twin_model(**settings):
        return cc.PCSModel(robot.robot, pieces_per_section=5, order=2, point_force_slots=0, coarse_twin=True,
                           settings=cc.SolverSettings(**settings))

    with using("vm"):
        guarded = twin_model().solve(actuation, loads)
        unguarded = twin_model(twin_max_extra_stages=10 ** 6).solve(actuation, loads)
    assert checks.outcome(guarded, model, fine) == "ok"
    assert checks.outcome(unguarded, model, fine) == "OFF_PATH"


def test_pcs_model_labels():
    assert run.pcs_label("pcs") == (2, 5, False)
    assert run.pcs_label("pcs-twin") == (2, 5, True)
    assert run.pcs_label("pcs-1x10") == (1, 10, False)
    assert run.pcs_label("pcs-4x3-twin") == (4, 3, True)
    for bad in ("pcs-3x5", "pcs-1x0", "pcs-1x", "pcs-1x10-2x5", "pcsx"):
        with pytest.raises(SystemExit, match="a PCS model is"):
            run.pcs_label(bad)
