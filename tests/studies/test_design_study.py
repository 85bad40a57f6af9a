"""The design study's own pieces: its settings (the package's plus targets, load and corridor),
the anatomy case end to end (quick size) and the stability rows. The corridor geometry is tested in
tests/design/test_corridor.py; the default study's --quick run is in test_studies.py."""

from __future__ import annotations

import numpy as np
import pytest

from studies.design_optimization.settings import DesignSettings


@pytest.mark.parametrize("field, value", [
    ("pieces_per_section", 0), ("tip_force", (0.0, 1.0)), ("target_set", "grid"), ("target_count", 0),
    ("target_radius", -1.0), ("strain_limit", 0.0), ("max_relative_rotation", 0.0), ("stability_floor", -0.1),
    ("hessian", "gauss-newton"), ("mu_strategy", "probing"), ("objective", "max"), ("max_iter", -1),
    ("tolerance", 0.0), ("settle_iterations", 0), ("initial_samples", 0), ("threads", 0),
    ("derivative_directions", 0), ("build", "c"), ("corridor", "tube"), ("stop_rule", 1), ("seed", -1),
    ("actuation_regularization", -1.0), ("scale_design", "yes"), ("reach_tolerance", float("nan")),
])
def test_settings_reject_invalid_fields(field, value):
    with pytest.raises(ValueError, match=field):
        DesignSettings(**{field: value})


def test_corridor_target_set_needs_a_corridor():
    with pytest.raises(ValueError, match="corridor"):
        DesignSettings(target_set="corridor")


def test_corridor_case_quick(tmp_path):
    from studies.design_optimization import run

    out = tmp_path / "corridor"
    summary = run.main(["--quick", "--corridor", "--output", str(out), "--no-progress"])
    for name in ("corridor_targets.csv", "corridor.png", "corridor.rrd", "corridor_summary.json"):
        assert (out / name).exists(), name
    # every target verified by an independent cold PCS solve within 0.1 mm ...
    assert all(summary["verified_pcs_converged"])
    assert max(summary["verified_pcs_errors_mm"]) <= 0.1
    # ... with its backbone inside the corridor at every node
    assert all(summary["corridor_inside_all_nodes"])
    assert min(summary["corridor_min_clearance_mm"]) >= 0.0
    # the Table 2 start is not (the corridor binds) and the optimum differs from it
    assert not all(summary["start_inside_all_nodes"])
    start, optimum = np.array(summary["table2_design"]), np.array(summary["optimized_design"])
    assert np.max(np.abs(optimum - start) / np.abs(start)) > 0.05


def test_stability_rows_lift_low_margins():
    """With the floor raised above some first-solve margins, the second solves (stability rows
    u^T J v >= floor for those targets) end with every margin at the floor or above, and every
    target still verified by a cold solve."""
    from studies.design_optimization.problem import DesignProblem

    floor = 0.85
    settings = DesignSettings(pieces_per_section=2, target_count=4, max_iter=80, initial_samples=60,
                              stability_floor=floor, threads=2)
    problem = DesignProblem(settings)
    actuation_start, unknowns_start = problem.initial_guess()
    result = problem.optimize(problem.table2_design, actuation_start, unknowns_start)
    flagged = result["stability_targets"]
    assert flagged and np.all(result["first_solve_margins"][flagged] < floor)
    assert np.all(result["stability_margins"] >= floor * (1 - 1e-6))
    rows = problem.verify_point(result["design"], result["actuation_variables"], settings.targets())
    assert all(row["converged"] and row["error_m"] <= 1e-4 for row in rows)
