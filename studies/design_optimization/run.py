"""Tube design optimization with IPOPT: precurvatures and curved lengths of a three-tube robot
(diameters and moduli of the paper's Table 2) so that it reaches a set of targets under a tip load.
The problem, the NLP and its kernels are the package's (``ctr_casadi/design/``; docs/design.md).

    python -m studies.design_optimization.run [--quick] [--output DIR] [--targets N]
        [--target-set ring|random] [--threads T] [--hessian exact|limited-memory]
        [--mu-strategy monotone|adaptive] [--no-stop-rule] [--max-iter N]
    python -m studies.design_optimization.run --scale [--scale-counts 8,16,32,64] [--scale-sets ring,random]
    python -m studies.design_optimization.run --corridor

Default: (1) starting actuations from random Table 2 equilibria (closest tip per target); (2) the
NLP with the design FIXED at Table 2: the best tips the Table 2 robot can reach; (3) the NLP with
the design free, from the Table 2 design (plus stability solves if a margin is below the floor);
(4) every optimized target verified by an independent cold ``model.solve`` (PCS) and by the
Cosserat model. ``--scale``: the design NLP for 8..64 targets on a ring and in a random region
(table). ``--corridor``: the anatomy case -- the backbone inside a curved access corridor,
targets beyond its exit; drawn with the corridor (PNG and a Rerun recording).
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np

from ctr_casadi.codegen.functions import BACKENDS, FunctionBuildSettings
from ctr_casadi.design.corridor import Corridor
from ctr_casadi.design.stopping import STOPPING_RULE
from ctr_casadi.design.verification import cosserat_model
from studies.common import Progress, environment_note, parse_arguments, write_table

from . import figures
from .problem import DesignProblem
from .report import build_summary, clean, design_rows, ipopt_row, scale_row, verify
from .settings import HESSIANS, MU_STRATEGIES, DesignSettings

NAME = "design_optimization"


def _arguments(parser) -> None:
    parser.add_argument("--targets", type=int, default=None, help="number of targets (default 8, quick 4)")
    parser.add_argument("--target-set", choices=("ring", "random"), default="ring")
    parser.add_argument("--pieces", type=int, default=None, help="PCS pieces per section (default 7, quick 2)")
    parser.add_argument("--threads", type=int, default=2, help="threads of the kernels' map over targets (default 2)")
    parser.add_argument("--hessian", choices=HESSIANS, default=None)
    parser.add_argument("--mu-strategy", choices=MU_STRATEGIES, default=None)
    parser.add_argument("--no-stop-rule", action="store_true", help="run IPOPT to its own convergence")
    parser.add_argument("--max-iter", type=int, default=None, help="IPOPT iteration limit of the design NLP (default 400)")
    parser.add_argument("--samples", type=int, default=None, help="random Table 2 samples for the starts (default 2000)")
    parser.add_argument("--design-start", default="table2",
                        help='design the NLP starts from: "table2" or kappa_1..3 (1/m), Lc_1..3 (mm), comma-separated')
    parser.add_argument("--rotation-bound", type=float, default=None,
                        help="bound of the base rotations alpha_i in the NLP [deg] (default 360)")
    parser.add_argument("--scale", action="store_true", help="the scale table (targets x target sets)")
    parser.add_argument("--scale-counts", default="8,16,32,64", help="target counts of --scale")
    parser.add_argument("--scale-sets", default="ring,random", help="target sets of --scale")
    parser.add_argument("--corridor", action="store_true", help="the anatomy case (access corridor)")
    parser.add_argument("--backend", choices=BACKENDS, default="auto", help="compiled kernels or CasADi's VM")


def settings_for(args) -> tuple[DesignSettings, int]:
    """(settings of the free-design NLP, IPOPT iteration limit of the fixed-design NLP)."""
    base = DesignSettings(pieces_per_section=2, target_count=4, max_iter=80, initial_samples=60) if args.quick \
        else DesignSettings(pieces_per_section=7, target_count=8, max_iter=400, initial_samples=2000)
    changes = {"seed": args.seed, "threads": args.threads, "build": FunctionBuildSettings(backend=args.backend),
               "target_set": args.target_set, "progress": not args.no_progress, "stop_rule": not args.no_stop_rule}
    for name, value in (("target_count", args.targets), ("pieces_per_section", args.pieces), ("hessian", args.hessian),
                        ("mu_strategy", args.mu_strategy), ("max_iter", args.max_iter),
                        ("initial_samples", args.samples)):
        if value is not None:
            changes[name] = value
    if args.rotation_bound is not None:
        changes["rotation_bound"] = float(np.radians(args.rotation_bound))
    return replace(base, **changes), (30 if args.quick else 40)


def design_start(args, problem: DesignProblem) -> np.ndarray:
    """The design the free-design NLP starts from (``--design-start``)."""
    if args.design_start == "table2":
        return problem.table2_design
    values = np.array([float(v) for v in args.design_start.split(",")])
    if values.shape != problem.table2_design.shape:
        raise ValueError(f"--design-start needs 6 numbers (kappa_1..3 in 1/m, Lc_1..3 in mm), got {args.design_start!r}")
    return values


def _sampling_bar(settings: DesignSettings):
    bar = Progress(settings.initial_samples, "starting actuations (samples)", settings.progress)
    bar.bar.leave = False
    return bar


def _starts(problem: DesignProblem):
    """(actuation starts, unknowns starts, seconds) with a progress bar of the samples."""
    bar = _sampling_bar(problem.settings)
    t0 = time.perf_counter()
    actuation_start, unknowns_start = problem.initial_guess(progress=lambda n: bar.bar.update(n))
    bar.bar.close()
    return actuation_start, unknowns_start, time.perf_counter() - t0


def _verify_all(problem, results: list, cosserat) -> tuple[list, float]:
    bar = Progress(sum(len(r["tips"]) for r in results), "verification (cold PCS + Cosserat)", problem.settings.progress)
    bar.bar.leave = False
    t0 = time.perf_counter()
    rows = [verify(problem, r, cosserat, bar.step) for r in results]
    return rows, time.perf_counter() - t0


def run_default(args, settings, fixed_max_iter) -> dict:
    phases = Progress(5, "design study", settings.progress)
    problem = DesignProblem(settings)
    actuation_start, unknowns_start, sampling_time = _starts(problem)
    phases.step("done: starts")
    fixed = problem.with_settings(max_iter=fixed_max_iter, settle_tip_motion=1e-6)
    result_fixed = fixed.optimize(problem.table2_design, actuation_start, unknowns_start, free_design=False,
                                  label="IPOPT, Table 2 design fixed")
    phases.step("done: NLP, design fixed")
    result_free = problem.optimize(design_start(args, problem), actuation_start, unknowns_start, free_design=True,
                                   label="IPOPT, design free")
    phases.step("done: NLP, design free")
    cosserat = cosserat_model(problem)  # cold solves, settings.cosserat_steps RK4 steps per segment
    (rows_fixed, rows_free), verification_time = _verify_all(problem, [result_fixed, result_free], cosserat)
    phases.step("done: verification")
    t0 = time.perf_counter()
    columns = [c for c in rows_free[0] if not c.startswith("_")]
    write_table(rows_free, args.output / "targets_optimized", columns, "Optimized design: every target verified")
    write_table(rows_fixed, args.output / "targets_table2", columns, "Table 2 design: best reachable (NLP with the design fixed)")
    write_table(design_rows(problem, result_free), args.output / "design", title="Design: Table 2 start and optimum")
    ipopt_rows = [ipopt_row("Table 2 design fixed", result_fixed, rows_fixed), ipopt_row("design free", result_free, rows_free)]
    write_table(ipopt_rows, args.output / "ipopt", title="IPOPT runs")
    figures.plot_shapes(problem, rows_fixed, rows_free, args.output / "shapes.png")
    phases.step("done: tables and figure")
    return {
        "case": "targets", "target_set": settings.target_set,
        "pieces_per_section": settings.pieces_per_section, "tip_force_N": list(settings.tip_force),
        "stability_floor": settings.stability_floor, "strain_limit": settings.strain_limit,
        "hessian": settings.hessian, "mu_strategy": settings.mu_strategy, "threads": settings.threads,
        "stopping_rule": STOPPING_RULE if settings.stop_rule else "off (IPOPT's own convergence test)",
        "targets_m": settings.targets(), "table2_design": problem.table2_design,
        "optimized_design": result_free["design"], "ipopt": ipopt_rows,
        "verified_pcs_errors_mm": [r["pcs_tip_error_mm"] for r in rows_free],
        "verified_pcs_converged": [bool(r["pcs_converged"]) for r in rows_free],
        "cosserat_pcs_gap_mm": [r["cosserat_pcs_gap_mm"] for r in rows_free],
        "cosserat_converged": [bool(r["cosserat_converged"]) for r in rows_free],
        "table2_best_errors_mm": [r["pcs_tip_error_mm"] for r in rows_fixed],
        "stability_margins_first_solve": result_free["first_solve_margins"],
        "stability_targets": result_free["stability_targets"],
        "timing_s": {"sampling": sampling_time, "ipopt_fixed_design": result_fixed["ipopt_time_total_s"],
                     "ipopt_free_design": result_free["ipopt_time_total_s"], "verification": verification_time,
                     "tables_and_figure": time.perf_counter() - t0},
        "builds": build_summary(problem),
    }


def run_corridor(args, settings) -> dict:
    phases = Progress(4, "design study, corridor", settings.progress)
    settings = replace(settings, corridor=Corridor.arc(), target_set="corridor")
    problem = DesignProblem(settings)
    actuation_start, unknowns_start, sampling_time = _starts(problem)
    phases.step("done: starts")
    result = problem.optimize(problem.table2_design, actuation_start, unknowns_start, free_design=True,
                              label="IPOPT, corridor")
    phases.step("done: NLP, design free")
    cosserat = cosserat_model(problem)  # cold solves, settings.cosserat_steps RK4 steps per segment
    start = {**result, "design": problem.table2_design, "actuation_variables": actuation_start,
             "tips": 0 * result["tips"], "tip_errors_m": 0 * result["tip_errors_m"],
             "stability_margins": 0 * result["stability_margins"]}
    rows, start_rows = verify(problem, result, cosserat), verify(problem, start, None)
    phases.step("done: verification")
    for row in rows:
        row["_design"] = result["design"]
    columns = [c for c in rows[0] if not c.startswith("_")]
    write_table(rows, args.output / "corridor_targets", columns, "Corridor case: every target verified")
    write_table(design_rows(problem, result), args.output / "corridor_design", title="Corridor case: design")
    ipopt_rows = [ipopt_row("corridor, design free", result, rows)]
    write_table(ipopt_rows, args.output / "corridor_ipopt", title="Corridor case: IPOPT")
    figures.plot_corridor(problem, rows, args.output / "corridor.png")
    figures.log_corridor_rerun(problem, rows, str(args.output / "corridor.rrd"))
    phases.step("done: tables, figure, recording")
    return {
        "case": "corridor", "corridor": settings.corridor.__dict__,
        "pieces_per_section": settings.pieces_per_section, "targets_m": settings.targets(),
        "table2_design": problem.table2_design, "optimized_design": result["design"],
        "stopping_rule": STOPPING_RULE if settings.stop_rule else "off",
        "ipopt": ipopt_rows,
        "verified_pcs_errors_mm": [r["pcs_tip_error_mm"] for r in rows],
        "verified_pcs_converged": [bool(r["pcs_converged"]) for r in rows],
        "corridor_inside_all_nodes": [bool(r["corridor_inside_all_nodes"]) for r in rows],
        "corridor_min_clearance_mm": [r["corridor_min_clearance_mm"] for r in rows],
        "corridor_min_clearance_between_nodes_mm": [r["corridor_min_clearance_between_nodes_mm"] for r in rows],
        "start_inside_all_nodes": [bool(r["corridor_inside_all_nodes"]) for r in start_rows],
        "cosserat_pcs_gap_mm": [r["cosserat_pcs_gap_mm"] for r in rows],
        "nlp_corridor_max": result["corridor_max"],
        "stability_targets": result["stability_targets"],
        "timing_s": {"sampling": sampling_time, "ipopt": result["ipopt_time_total_s"]},
        "builds": build_summary(problem),
    }


def run_scale(args, settings) -> dict:
    counts = [int(c) for c in args.scale_counts.split(",")]
    target_sets = [t.strip() for t in args.scale_sets.split(",")]
    phases = Progress(len(counts) * len(target_sets), "scale", settings.progress)
    rows = []
    for target_set in target_sets:
        for K in counts:
            t0 = time.perf_counter()
            s = replace(settings, target_count=K, target_set=target_set)
            problem = DesignProblem(s)
            actuation_start, unknowns_start, _ = _starts(problem)
            result = problem.optimize(design_start(args, problem), actuation_start, unknowns_start, free_design=True,
                                      label=f"IPOPT, {target_set} {K}")
            checks = verify(problem, result, None)
            start = f"closest of {s.initial_samples} samples, design {args.design_start}"
            rows.append(scale_row(s, result, checks, time.perf_counter() - t0, start))
            write_table(rows, args.output / "scale", title="Design NLP at scale (every target verified by a cold solve)")
            phases.step(f"done: {target_set} {K}")
    return {"case": "scale", "rows": rows, "pieces_per_section": settings.pieces_per_section}


def main(argv=None) -> dict:
    """Run the study; returns a summary dict (also written as summary.json / scale / corridor)."""
    started, cpu = time.perf_counter(), time.process_time()
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    settings, fixed_max_iter = settings_for(args)
    if args.scale:
        summary, name = run_scale(args, settings), "scale_summary.json"
    elif args.corridor:
        summary, name = run_corridor(args, settings), "corridor_summary.json"
    else:
        summary, name = run_default(args, settings, fixed_max_iter), "summary.json"
    summary["quick"] = bool(args.quick)
    summary["environment"] = environment_note()
    summary["study_time_s"] = time.perf_counter() - started
    summary["study_cpu_time_s"] = time.process_time() - cpu
    summary = clean(summary)
    (args.output / name).write_text(json.dumps(summary, indent=2))
    print(f"wrote {args.output / name}; every output of this run is in {args.output}")
    errors = summary.get("verified_pcs_errors_mm")
    if errors:  # the headline: how close the verified robots come to the targets
        print(f"{summary.get('case', 'scale')}: verified PCS tip errors max {max(errors):.3g} mm over {len(errors)} "
              f"targets, {sum(summary.get('verified_pcs_converged', []))} converged; study {summary['study_time_s']:.3g} s")
    return summary


if __name__ == "__main__":
    main()
