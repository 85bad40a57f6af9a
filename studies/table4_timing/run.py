"""Table 4 of the paper: computation time of PCC, PCS (helical) and Cosserat over random
configurations of the Table 2 robot, for the Table 3 point forces and a distributed force; Python
solves and generated C (``ctr_casadi.codegen``), and the paper's Lyapunov loop beside Newton.

    python -m studies.table4_timing.run [--quick] [--output DIR] [--count N] [--no-codegen]

Every solve is a COLD solve (no guess), as in the paper's 50 tests. Times are wall times of
``model.solve`` (Python: CasADi's virtual machine + our continuation logic; this study runs it in
the VM whatever ``CTR_CASADI_BACKEND`` says, ``codegen.backend.using("vm")``, since its compiled
rows are the ``[generated C]`` ones) and of ``GeneratedModel.solve`` (compiled fast_newton with the
load-continuation fallback of codegen).
"""

from __future__ import annotations

import json

import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen import backend
from ctr_casadi.models.pcc import PCCModel
from ctr_casadi.models.pcs import PCSModel
from studies.common import (write_summary, Progress, environment_note, paper_load_cases, parse_arguments,
                            random_table2_configurations, tip_error_percent, write_table)

NAME = "table4_timing"
#: The paper's Table 4, average time per configuration [s]: (distributed force, point force).
PAPER = {"PCC": (0.0012, 0.0012), "PCS": (0.069, 0.0115), "Cosserat": (236.8, 72.6)}


def _arguments(parser) -> None:
    parser.add_argument("--count", type=int, default=None, help="random configurations (default 50, quick 3)")
    parser.add_argument("--paper-count", type=int, default=10,
                        help="configurations for the paper-formulation rows (Newton on 3 x corners unknowns is slow)")
    parser.add_argument("--no-codegen", action="store_true", help="skip the generated-C rows")


def _paper(label: str, case: str) -> float:
    key = "PCC" if label.startswith("PCC") else "Cosserat" if label.startswith("Cosserat") else "PCS"
    return PAPER[key][0 if case == "distributed force" else 1]


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    count = args.count or (3 if args.quick else 50)
    use_codegen = not (args.no_codegen or args.quick)
    robot = cc.presets.table2()
    pieces = 10
    models = {
        "PCC": PCCModel(robot),
        "PCS order 1 (paper), N=10, Newton": PCSModel(robot, pieces_per_section=pieces, order=1),
        "PCS order 2, N=10, Newton": PCSModel(robot, pieces_per_section=pieces, order=2),
        "PCS order 2, N=5, Newton": PCSModel(robot, pieces_per_section=5, order=2),
        "PCS order 1 (paper), N=10, paper formulation, Newton": PCSModel(robot, pieces_per_section=pieces, order=1, formulation="paper"),
        "PCS order 1 (paper), N=10, paper formulation, Lyapunov loop": PCSModel(
            robot, pieces_per_section=pieces, order=1, formulation="paper", solver="lyapunov"),
        "Cosserat, 40 RK4 steps/segment": cc.CosseratModel(robot, steps_per_segment=40),
    }
    if args.quick:
        # the paper formulation's Newton (3 x corners unknowns) takes seconds per cold solve
        del models["PCS order 1 (paper), N=10, paper formulation, Newton"]
    if use_codegen:
        from ctr_casadi import codegen

        for label in ("PCS order 1 (paper), N=10, Newton", "PCS order 2, N=5, Newton", "Cosserat, 40 RK4 steps/segment"):
            models[label.replace("Newton", "").rstrip(", ") + " [generated C]"] = codegen.generate(models[label], with_jacobians=False)
        # the paper's row with the opt-in coarse twin (PCSModel(coarse_twin=True): the load ramp on
        # order 2 / 2 pieces, polished on the model; opt-in, docs/solving.md)
        twin = PCSModel(robot, pieces_per_section=pieces, order=1, coarse_twin=True)
        models["PCS order 1 (paper), N=10, coarse twin [generated C]"] = codegen.generate(twin, with_jacobians=False)
    configurations = random_table2_configurations(count, seed=args.seed)
    reference_label = "Cosserat, 40 RK4 steps/segment"
    rows = []
    with backend.using("vm"):  # the Python rows; GeneratedModel.solve is the compiled one
        _time_cases(models, configurations, reference_label, count, args, rows)
    write_table(rows, args.output / "table4", title="Average computation time per configuration (cold solves)")
    summary = {"quick": bool(args.quick), "environment": environment_note(), "configurations": count,
               "codegen": use_codegen, "rows": rows}
    write_summary(args.output, summary, default=float)
    for row in rows:  # the headline: mean cold solve time per model and load case
        print(f"{row['load_case']:<17} {row['model']:<58} mean {1e3 * row['mean_time_s']:.3g} ms, "
              f"{row['converged']}/{row['configurations']} converged")
    return summary


def _time_cases(models: dict, configurations, reference_label: str, count: int, args, rows: list) -> None:
    """Every model on every configuration of both load cases; appends one row per (case, model)."""
    for case, loads in paper_load_cases().items():
        progress = Progress(count, f"table4 {case}", not args.no_progress)
        per_model = {label: [] for label in models}
        for index, actuation in enumerate(configurations):
            reference = models[reference_label].solve(actuation, loads)
            for label, model in models.items():
                if "paper formulation" in label and index >= args.paper_count:
                    continue
                sol = reference if label == reference_label else model.solve(actuation, loads)
                per_model[label].append((sol.solve_time_s, sol.iterations, sol.converged,
                                         tip_error_percent(sol, reference) if reference.converged and sol.converged else np.nan))
            progress.step()
        for label, values in per_model.items():
            times, iterations, converged, errors = (np.array(v) for v in zip(*values))
            rows.append({
                "load_case": case, "model": label, "configurations": len(values), "converged": int(converged.sum()),
                "mean_time_s": times.mean(), "median_time_s": float(np.median(times)), "max_time_s": times.max(),
                "mean_iterations": iterations.mean(), "mean_je_vs_cosserat_percent": float(np.nanmean(errors)) if np.any(np.isfinite(errors)) else float("nan"),
                "max_je_vs_cosserat_percent": float(np.nanmax(errors)) if np.any(np.isfinite(errors)) else float("nan"),
                "paper_mean_time_s": _paper(label, case),
            })


if __name__ == "__main__":
    main()
