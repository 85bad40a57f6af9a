"""Every study's --quick mode, run as the test suite runs it (outputs exist and hold numbers the
library computed). The studies live in ``studies/`` (``python -m studies.<name>.run``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from studies.common import read_csv

# Each study's quick run took 20 s to 4 min here (IPOPT, a Dask cluster, many solves).
pytestmark = pytest.mark.slow


def _run(module, tmp_path, *extra):
    out = tmp_path / module.NAME
    summary = module.main(["--quick", "--output", str(out), "--no-progress", *extra])
    return out, summary


def test_design_optimization(tmp_path):
    from studies.design_optimization import run

    out, summary = _run(run, tmp_path)
    for name in ("design.csv", "design.md", "ipopt.csv", "ipopt.md", "targets_optimized.csv",
                 "targets_table2.csv", "shapes.png", "summary.json"):
        assert (out / name).exists(), name
    assert summary == json.loads((out / "summary.json").read_text())
    # every optimized target verified by an independent cold PCS solve, within 0.1 mm
    assert all(summary["verified_pcs_converged"])
    assert max(summary["verified_pcs_errors_mm"]) <= 0.1
    targets = read_csv(out / "targets_optimized.csv")
    assert len(targets) == len(summary["targets_m"]) >= 4
    assert all(float(row["pcs_tip_error_mm"]) <= 0.1 for row in targets)
    # the Cosserat model was solved at every optimized target (the gap is reported, finite)
    assert all(row["cosserat_converged"] == "True" for row in targets)
    assert all(math.isfinite(g) for g in summary["cosserat_pcs_gap_mm"])
    # the optimum differs from the start (the Table 2 design), which cannot reach every target
    start, optimum = np.array(summary["table2_design"]), np.array(summary["optimized_design"])
    assert np.max(np.abs(optimum - start) / np.abs(start)) > 0.05
    assert max(summary["table2_best_errors_mm"]) > 1.0
    # the stability floor and the strain limit hold at the optimum
    free = [row for row in summary["ipopt"] if row["nlp"] == "design free"][0]
    assert free["iterations"] > 0 and free["time_s"] > 0
    assert free["min_stability_margin"] >= summary["stability_floor"] * (1 - 1e-6)
    design = read_csv(out / "design.csv")
    assert all(float(row["strain_at_optimum_percent"]) <= 100 * summary["strain_limit"] for row in design[:3])


def test_workspace_and_dask_sweep(tmp_path):
    from studies.workspace_sweep import run

    out, summary = _run(run, tmp_path, "--dask-local", "2", "--reference-check", "3")
    for name in ("workspace.csv", "workspace.md", "workspace.png", "workspace.rrd", "workspace_tips.npy",
                 "design_sweep.csv", "summary.json"):
        assert (out / name).exists(), name
    tips = np.load(out / "workspace_tips.npy")
    workspace = summary["workspace"]
    assert tips.shape == (workspace["converged"], 3)
    assert workspace["converged"] >= 0.95 * workspace["configurations"]
    assert np.all(np.isfinite(tips)) and np.all(tips[:, 2] > 0)
    # the workspace model (PCS order 4, 1 piece per section) against Cosserat at 3 checked rows
    assert workspace["reference_rows"] == 3
    # the study's own 200 checked rows: 54 um mean, 370 um at most (README); a wrong model is mm off
    assert 0 < workspace["tip_error_vs_cosserat_max_um"] < 400
    # the Dask sweep (LocalCluster, 2 workers) gives the same results as the local one
    assert summary["dask_equals_local"] is True
    rows = read_csv(out / "design_sweep.csv")
    local = [r for r in rows if r["where"] == "local processes"]
    remote = [r for r in rows if r["where"].startswith("dask")]
    assert len(local) == len(remote) >= 2
    for a, b in zip(local, remote):
        for key in ("objective", "opt_kappa1", "opt_kappa2", "opt_kappa3", "opt_Lc1_mm", "opt_Lc2_mm", "opt_Lc3_mm"):
            assert float(a[key]) == pytest.approx(float(b[key]), rel=1e-9, abs=1e-12)
        assert a["iterations"] == b["iterations"]


def test_cold_generated_cosserat_with_and_without_the_twin(tmp_path):
    from studies.table4_timing import cold_c

    out, summary = _run(cold_c, tmp_path)
    assert (out / "cold_c.csv").exists() and (out / "cold_c.json").exists()
    (row,) = summary["rows"]
    assert row["configurations"] == 3
    assert row["twin_converged"] == row["own_converged"] == row["statuses_agree"] == 3
    assert row["max_tip_difference_m"] < 1e-9 and row["twin_median_ms"] > 0


def test_table4_timing(tmp_path):
    from studies.table4_timing import run

    out, summary = _run(run, tmp_path)
    rows = read_csv(out / "table4.csv")
    assert (out / "table4.md").exists()
    models = {r["model"] for r in rows}
    assert any(m.startswith("PCC") for m in models) and any("Lyapunov" in m for m in models)
    assert any(m.startswith("Cosserat") for m in models)
    # the paper's Table 4 beside every row (s per configuration: distributed force, point force)
    paper = {"PCC": (0.0012, 0.0012), "PCS": (0.069, 0.0115), "Cosserat": (236.8, 72.6)}
    for row in rows:
        family = next(name for name in paper if row["model"].startswith(name))
        expected = paper[family][0 if row["load_case"] == "distributed force" else 1]
        assert float(row["paper_mean_time_s"]) == expected, row["model"]
        assert int(row["converged"]) <= int(row["configurations"])
    newton = [r for r in rows if r["model"] == "PCS order 2, N=10, Newton"]
    assert len(newton) == 2  # both load cases
    assert all(int(r["converged"]) == summary["configurations"] for r in newton)


def test_fig9_accuracy(tmp_path):
    from studies.fig9_accuracy import run

    out, summary = _run(run, tmp_path)
    assert (out / "fig9_point_force.png").exists() and (out / "fig9_distributed_force.png").exists()
    stats = {(r["load_case"], r["model"]): r for r in read_csv(out / "je_summary.csv")}
    assert len(stats) == 6
    for case in ("point force", "distributed force"):
        order1 = float(stats[(case, "PCS order 1 (paper), N=10")]["mean_je_percent"])
        order2 = float(stats[(case, "PCS order 2, N=10")]["mean_je_percent"])
        pcc = float(stats[(case, "PCC")]["mean_je_percent"])
        # PCC ignores the loads; the midpoint scheme is more accurate than the paper's
        assert 0 < order2 < order1 < pcc


def test_fig11_12_pieces(tmp_path):
    from studies.fig11_12_pieces import run

    out, summary = _run(run, tmp_path)
    for name in ("fig11_free_je_order1.png", "fig12_10g_je_order2.png", "fig12_10g_time_order1.png", "je_summary.csv"):
        assert (out / name).exists(), name
    stats = {(r["case"], r["model"]): r for r in read_csv(out / "je_summary.csv")}
    loaded_1 = float(stats[("fig12_10g", "order 2, N=1")]["mean_je_percent"])
    loaded_5 = float(stats[("fig12_10g", "order 2, N=5")]["mean_je_percent"])
    assert loaded_5 < loaded_1  # more pieces, smaller error under load
    assert all(float(r["median_solve_time_ms"]) > 0 for r in stats.values())


def test_fig13_14_tip_weight(tmp_path):
    from studies.fig13_14_tip_weight import run

    out, summary = _run(run, tmp_path)
    assert (out / "fig14_shapes.png").exists() and (out / "fig13_je_order1.png").exists()
    shapes = read_csv(out / "fig14_shapes.csv")
    assert {float(r["tip_weight_g"]) for r in shapes} == {0.0, 15.0, 50.0}
    by = {(float(r["tip_weight_g"]), r["model"]): float(r["tip_error_mm"]) for r in shapes}
    # unloaded at q_aI (both alpha = 0: planar, exact arcs) the PCS tip matches Cosserat's
    assert by[(0.0, "PCS order 2, N=5")] < 1e-3
    assert by[(15.0, "PCS order 2, N=5")] > by[(0.0, "PCS order 2, N=5")]


def test_default_model(tmp_path):
    from studies.default_model import run

    out, summary = _run(run, tmp_path)
    assert (out / "default_model.md").exists() and (out / "errors.csv").exists()
    table = {(row["order"], row["pieces"]): row for row in summary["table"]}
    assert all(row["converged"] == row["configurations"] == 4 for row in table.values())
    # the error falls with the pieces (order 2: 5 against 2) and is a tip distance, > 0
    assert 0 < table[(2, 5)]["mean_je_percent"] < table[(2, 2)]["mean_je_percent"]
    assert all(row["max_je_percent"] >= row["mean_je_percent"] > 0 for row in table.values())


def test_batch_against_the_naive_loop(tmp_path):
    from studies.batch_vs_naive import run

    out, summary = _run(run, tmp_path)
    assert (out / "batch_vs_naive.csv").exists() and (out / "batch_vs_naive.md").exists()
    rows = {row["solver"].split(",")[0]: row for row in summary["rows"]}
    batches = [row for row in summary["rows"] if row["solver"].startswith("solve_batch")]
    assert len(batches) == 2 and all(row["converged"] == row["configurations"] == 20 for row in batches)
    assert rows["naive loop: PCS order 1"]["ratio_to_naive_loop"] == 1.0
    # each ratio is the row's time over the naive loop's, both measured in this run
    naive_us = rows["naive loop: PCS order 1"]["per_configuration_us"]
    for row in batches:
        assert row["ratio_to_naive_loop"] == pytest.approx(row["per_configuration_us"] / naive_us, rel=1e-12)
