"""Tube design optimization with IPOPT: precurvatures and curved lengths of a three-tube robot
(diameters and moduli of the paper's Table 2) so that it reaches eight targets under a tip load.
The NLP is described in ``problem.py``.

    python -m studies.design_optimization.run [--quick] [--output DIR]

Steps: (1) starting actuations from random Table 2 solves (closest tip per target); (2) the NLP
with the design FIXED at Table 2: the best tip errors the Table 2 robot can reach; (3) the NLP with
the design free, from the Table 2 design; (4) verification of every optimized target by an
independent cold ``model.solve`` (PCS) and by the Cosserat model.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np

import ctr_casadi as cc
from studies.common import Progress, environment_note, parse_arguments, write_table

from .problem import DesignProblem, DesignSettings

NAME = "design_optimization"
#: Verified PCS tip error that counts as "reached" [m].
REACH_TOLERANCE = 1e-4


def settings_for(quick: bool) -> tuple[DesignSettings, int]:
    """(settings of the free-design NLP, IPOPT iteration limit of the fixed-design NLP)."""
    if quick:
        return DesignSettings(pieces_per_section=2, target_count=4, max_iter=60, initial_samples=40), 15
    return DesignSettings(pieces_per_section=5, max_iter=400, initial_samples=200), 300


def verify(problem: DesignProblem, result: dict, cosserat: cc.CosseratModel, progress: Progress) -> list[dict]:
    """Independent cold PCS solves and Cosserat solves at the NLP's actuations and design."""
    settings = problem.settings
    robot = problem.robot_of(result["design"])
    loads = settings.loads()
    rows = []
    for k, target in enumerate(settings.targets()):
        actuation = problem.actuation_of(result["actuation_variables"][k])
        pcs = problem.model.solve(actuation, loads, robot=robot)
        exact = cosserat.solve(actuation, loads, robot=robot)
        progress.step(f"target {k}")
        rows.append({
            "target": k,
            "x_mm": 1e3 * target[0], "y_mm": 1e3 * target[1], "z_mm": 1e3 * target[2],
            "nlp_tip_error_mm": 1e3 * result["tip_errors_m"][k],
            "pcs_converged": pcs.converged,
            "pcs_tip_error_mm": 1e3 * float(np.linalg.norm(pcs.tip_position - target)),
            "pcs_vs_nlp_mm": 1e3 * float(np.linalg.norm(pcs.tip_position - result["tips"][k])),
            "cosserat_converged": exact.converged,
            "cosserat_tip_error_mm": 1e3 * float(np.linalg.norm(exact.tip_position - target)),
            "cosserat_pcs_gap_mm": 1e3 * float(np.linalg.norm(exact.tip_position - pcs.tip_position)),
            "cosserat_pcs_gap_percent": 100.0 * float(np.linalg.norm(exact.tip_position - pcs.tip_position)) / exact.arc_length[-1],
            "stability_margin": result["stability_margins"][k],
            "alpha_deg": " ".join(f"{np.degrees(a):.1f}" for a in actuation.alpha),
            "beta_mm": " ".join(f"{1e3 * b:.2f}" for b in actuation.beta),
            "_pcs": pcs, "_cosserat": exact,
        })
    return rows


def plot(problem: DesignProblem, rows_fixed: list[dict], rows_free: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    targets = 1e3 * problem.settings.targets()
    fig = plt.figure(figsize=(11, 5))
    for column, (rows, title) in enumerate(((rows_fixed, "Table 2 design (best reachable)"), (rows_free, "optimized design"))):
        ax = fig.add_subplot(1, 2, column + 1, projection="3d")
        for row in rows:
            backbone = 1e3 * row["_pcs"].backbone
            ax.plot(backbone[:, 0], backbone[:, 1], backbone[:, 2], color="C0", lw=1)
            cos = 1e3 * row["_cosserat"].backbone
            ax.plot(cos[:, 0], cos[:, 1], cos[:, 2], color="C1", lw=0.8, ls="--")
        ax.scatter(targets[:, 0], targets[:, 1], targets[:, 2], color="red", marker="x", s=40, label="targets")
        ax.plot([], [], color="C0", label="PCS (verified solve)")
        ax.plot([], [], color="C1", ls="--", label="Cosserat")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.set_title(title)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> dict:
    """Run the study; returns a summary dict (also written as summary.json)."""
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv)
    settings, fixed_max_iter = settings_for(args.quick)
    settings = replace(settings, seed=args.seed)
    problem = DesignProblem(settings)
    cosserat = cc.CosseratModel(problem.base_robot, steps_per_segment=20 if args.quick else 40)
    K = settings.target_count

    progress = Progress(settings.initial_samples, "starting actuations", not args.no_progress)
    actuation_start, unknowns_start = problem.initial_guess(progress=lambda: progress.step())

    fixed = replace(settings, max_iter=fixed_max_iter)
    fixed_problem = DesignProblem(fixed) if fixed_max_iter != settings.max_iter else problem
    result_fixed = fixed_problem.optimize(problem.table2_design, actuation_start, unknowns_start, free_design=False)
    result_free = problem.optimize(problem.table2_design, actuation_start, unknowns_start, free_design=True)

    progress = Progress(2 * K, "verification", not args.no_progress)
    rows_fixed = verify(problem, result_fixed, cosserat, progress)
    rows_free = verify(problem, result_free, cosserat, progress)

    columns = [c for c in rows_free[0] if not c.startswith("_")]
    write_table(rows_free, args.output / "targets_optimized", columns, "Optimized design: every target verified")
    write_table(rows_fixed, args.output / "targets_table2", columns, "Table 2 design: best reachable (NLP with the design fixed)")

    lower, upper = problem.design_bounds()
    names = [f"kappa_{i + 1} [1/m]" for i in range(3)] + [f"Lc_{i + 1} [mm]" for i in range(3)]
    design_rows = []
    for j, name in enumerate(names):
        row = {"parameter": name, "table2_start": problem.table2_design[j], "optimum": result_free["design"][j],
               "lower_bound": lower[j], "upper_bound": upper[j]}
        if j < 3:
            row["strain_at_optimum_percent"] = 100 * result_free["design"][j] * problem.outer_diameters[j] / 2
        design_rows.append(row)
    write_table(design_rows, args.output / "design", title="Design: Table 2 start and optimum")

    ipopt_rows = []
    for label, result, rows in (("Table 2 design fixed", result_fixed, rows_fixed), ("design free", result_free, rows_free)):
        errors = np.array([r["pcs_tip_error_mm"] for r in rows])
        ipopt_rows.append({
            "nlp": label, "return_status": result["return_status"], "iterations": result["iterations"],
            "time_s": result["time_s"], "objective": result["objective"],
            "targets_reached_0.1mm": int(np.sum(errors <= 1e3 * REACH_TOLERANCE)),
            "max_verified_error_mm": float(errors.max()),
            "max_cosserat_gap_mm": float(max(r["cosserat_pcs_gap_mm"] for r in rows)),
            "min_stability_margin": float(result["stability_margins"].min()),
        })
    write_table(ipopt_rows, args.output / "ipopt", title="IPOPT runs")
    plot(problem, rows_fixed, rows_free, args.output / "shapes.png")

    summary = {
        "quick": bool(args.quick),
        "environment": environment_note(),
        "pieces_per_section": settings.pieces_per_section,
        "tip_force_N": list(settings.tip_force),
        "stability_floor": settings.stability_floor,
        "strain_limit": settings.strain_limit,
        "targets_m": settings.targets().tolist(),
        "table2_design": problem.table2_design.tolist(),
        "optimized_design": result_free["design"].tolist(),
        "ipopt": ipopt_rows,
        "verified_pcs_errors_mm": [r["pcs_tip_error_mm"] for r in rows_free],
        "verified_pcs_converged": [bool(r["pcs_converged"]) for r in rows_free],
        "cosserat_pcs_gap_mm": [r["cosserat_pcs_gap_mm"] for r in rows_free],
        "table2_best_errors_mm": [r["pcs_tip_error_mm"] for r in rows_fixed],
    }
    (args.output / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
