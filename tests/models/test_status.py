"""Every Python solve says why it ended (``Solution.status``) and whether its root is stable."""

import numpy as np
import pytest

import ctr_casadi as cc


def random_untwisted(robot, rng):
    """A random valid actuation with every alpha equal (no relative rotation)."""
    lengths = np.array([t.length for t in robot.tubes])
    u, c = rng.uniform(0.0, 1.0), rng.uniform(0.0, 0.5) * lengths[-1]
    beta = (lengths - lengths[-1]) * (1.0 - u) + c  # tips L_n + u (L_i - L_n) - c: valid order
    return cc.Actuation([rng.uniform(-np.pi, np.pi)] * robot.n_tubes, beta)


@pytest.mark.parametrize("make", [lambda r: cc.CosseratModel(r, steps_per_segment=8),
                                  lambda r: cc.PCSModel(r, pieces_per_section=3)], ids=["cosserat", "pcs"])
def test_reference_sign_is_the_untwisted_unloaded_robots(make, table2, table5):
    """``reference_det_sign`` is the det sign of the untwisted, unloaded robot's root, on random
    designs (scaled lengths and stiffnesses) and insertions."""
    rng = np.random.default_rng(13)
    for robot in (table2, table5):
        p = robot.design_vector()
        for _ in range(3):
            scaled = np.array(p, dtype=float).reshape(robot.n_tubes, -1)
            scaled[:, 2:4] *= rng.uniform(0.7, 1.3)
            scaled[:, 5:7] *= rng.uniform(0.5, 2.0)
            design = cc.Robot.from_design_vector(scaled.ravel())
            model = make(design)
            solution = model.solve(random_untwisted(design, rng))
            assert solution.status is cc.SolveStatus.CONVERGED
            assert model.stability(solution)[1] == model.reference_det_sign


def test_solution_reports_status_reason_and_stability(table2, demo_actuation, table3_loads):
    model = cc.PCSModel(table2)
    solution = model.solve(demo_actuation, table3_loads)
    assert solution.status is cc.SolveStatus.CONVERGED and solution.converged
    assert solution.stable is True and solution.reason == cc.SolveStatus.CONVERGED.reason
    # the margin is the smallest singular value of the shooting Jacobian (numpy's SVD, not the model's)
    jacobian = np.asarray(model.shooting_jacobian_function(solution.unknowns, *model.encode(demo_actuation, table3_loads)))
    assert solution.stability_margin == pytest.approx(np.linalg.svd(jacobian, compute_uv=False).min(), rel=1e-12)
    assert 0 < solution.stability_margin < np.linalg.svd(jacobian, compute_uv=False).max()  # not a norm
    summary = solution.to_dict()
    assert summary["status"] == "CONVERGED" and summary["stable"] is True


def test_iteration_limit_is_reported(table2, demo_actuation, table3_loads):
    strict = cc.PCSModel(table2, settings=cc.SolverSettings(max_iter=1, continuation=False))
    solution = strict.solve(demo_actuation, table3_loads)
    assert solution.status is cc.SolveStatus.ITERATION_LIMIT and not solution.converged
    assert "iterations" in solution.reason


def test_failed_continuation_is_reported_as_branch_changed(table2, demo_actuation, table3_loads):
    """A load ramp that cannot reach the full load (here: too few solves allowed) is BRANCH_CHANGED."""
    settings = cc.SolverSettings(max_iter=3, max_continuation_solves=1, cold_start_load_number=0.0)
    solution = cc.PCSModel(table2, settings=settings).solve(demo_actuation, table3_loads)
    assert solution.status is cc.SolveStatus.BRANCH_CHANGED and not solution.converged


def test_a_root_polished_from_a_stopped_continuation_is_branch_changed(table2, demo_actuation, table3_loads):
    """The continuation stops early, the final Newton polish from its last point still converges:
    that root was never carried along the load, so it is BRANCH_CHANGED (as the generated solve
    says), never CONVERGED with strategy "failed"."""
    settings = cc.SolverSettings(max_continuation_solves=2, cold_start_load_number=0.0)
    solution = cc.PCSModel(table2, pieces_per_section=3, settings=settings).solve(demo_actuation, table3_loads)
    assert solution.strategy == "failed"
    assert solution.status is cc.SolveStatus.BRANCH_CHANGED and not solution.converged


def test_closed_form_model_is_stable(table2, demo_actuation):
    solution = cc.PCCModel(table2).solve(demo_actuation)
    assert solution.status is cc.SolveStatus.CONVERGED and solution.stable
    assert solution.stability_margin == float("inf")
