"""Tube design optimization with IPOPT: precurvatures and curved lengths of a three-tube robot
(diameters and moduli of the paper's Table 2) so that it reaches a set of targets under a tip load.
The NLP is described in ``problem.py``, its per-target kernels in ``kernels.py``.

    python -m studies.design_optimization.run [--quick] [--output DIR] [--targets N]
        [--target-set ring|random] [--threads T] [--hessian exact|limited-memory]
        [--mu-strategy monotone|adaptive] [--no-stop-rule]
    python -m studies.design_optimization.run --scale [--scale-counts 8,16,32,64]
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

import copy
import json
import time
from dataclasses import replace

import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen.functions import FunctionBuildSettings
from studies.common import environment_note, parse_arguments, write_table

from .corridor import Corridor
from .problem import HESSIANS, MU_STRATEGIES, TARGET_SETS, DesignProblem, DesignSettings

try:
    from tqdm import tqdm
except ImportError:  # pragma: no cover
    tqdm = None

NAME = "design_optimization"
#: Verified PCS tip error that counts as "reached" [m].
REACH_TOLERANCE = 1e-4
#: RK4 steps per segment of the verifying Cosserat model (12 meet 1 um on the benchmark set).
COSSERAT_STEPS = 16
STOPPING_RULE = (
    "IPOPT's iteration callback stops the solve (User_Requested_Stop) at the first iteration where "
    "(1) every target's NLP tip is within nlp_reach_tolerance of its target, (2) max |residual| <= "
    "residual_tolerance and |alpha_i - alpha_j| <= the bound (and the corridor rows hold), (3) the "
    "design changed by at most settle_tolerance (relative, max over the 6 parameters) in each of the "
    "last settle_iterations iterations, and (4) an independent cold model.solve at every target's "
    "actuation with the current design lands within reach_tolerance of its target (and inside the "
    "corridor at every node). Fixed design: (3)-(4) become 'no tip moved more than settle_tip_motion "
    "in each of the last settle_iterations iterations'.")


def _arguments(parser) -> None:
    parser.add_argument("--targets", type=int, default=None, help="number of targets (default 8, quick 4)")
    parser.add_argument("--target-set", choices=[t for t in TARGET_SETS if t != "corridor"], default="ring")
    parser.add_argument("--pieces", type=int, default=None, help="PCS pieces per section (default 7, quick 2)")
    parser.add_argument("--threads", type=int, default=2, help="threads of the kernels' map over targets (default 2)")
    parser.add_argument("--hessian", choices=HESSIANS, default=None)
    parser.add_argument("--mu-strategy", choices=MU_STRATEGIES, default=None)
    parser.add_argument("--no-stop-rule", action="store_true", help="run IPOPT to its own convergence")
    parser.add_argument("--max-iter", type=int, default=None, help="IPOPT iteration limit of the design NLP (default 400)")
    parser.add_argument("--scale", action="store_true", help="the scale table (targets x target sets)")
    parser.add_argument("--scale-counts", default="8,16,32,64", help="target counts of --scale")
    parser.add_argument("--corridor", action="store_true", help="the anatomy case (access corridor)")
    parser.add_argument("--backend", choices=("auto", "c", "vm"), default="auto", help="compiled kernels or CasADi's VM")


def settings_for(args) -> tuple[DesignSettings, int]:
    """(settings of the free-design NLP, IPOPT iteration limit of the fixed-design NLP)."""
    base = DesignSettings(pieces_per_section=2, target_count=4, max_iter=80, initial_samples=60) if args.quick \
        else DesignSettings(pieces_per_section=7, target_count=8, max_iter=400, initial_samples=200)
    changes = {"seed": args.seed, "threads": args.threads, "build": FunctionBuildSettings(backend=args.backend),
               "target_set": args.target_set, "progress": not args.no_progress, "stop_rule": not args.no_stop_rule}
    for name, value in (("target_count", args.targets), ("pieces_per_section", args.pieces), ("hessian", args.hessian),
                        ("mu_strategy", args.mu_strategy), ("max_iter", args.max_iter)):
        if value is not None:
            changes[name] = value
    return replace(base, **changes), (30 if args.quick else 40)


def verify(problem: DesignProblem, result: dict, cosserat: cc.CosseratModel | None, progress=None) -> list[dict]:
    """Independent cold PCS solves (and Cosserat solves from the PCS unknowns) at the NLP's
    actuations and design."""
    settings = problem.settings
    robot = problem.robot_of(result["design"])
    rows = []
    for k, target in enumerate(settings.targets()):
        actuation = problem.actuation_of(result["actuation_variables"][k])
        pcs = problem.model.solve(actuation, problem.loads, robot=robot)
        row = {
            "target": k, "x_mm": 1e3 * target[0], "y_mm": 1e3 * target[1], "z_mm": 1e3 * target[2],
            "nlp_tip_error_mm": 1e3 * result["tip_errors_m"][k],
            "pcs_converged": pcs.converged,
            "pcs_tip_error_mm": 1e3 * float(np.linalg.norm(pcs.tip_position - target)),
            "pcs_vs_nlp_mm": 1e3 * float(np.linalg.norm(pcs.tip_position - result["tips"][k])),
            "stability_margin": result["stability_margins"][k],
            "stability_row": k in result.get("stability_targets", []),
            "alpha_deg": " ".join(f"{np.degrees(a):.1f}" for a in actuation.alpha),
            "beta_mm": " ".join(f"{1e3 * b:.2f}" for b in actuation.beta),
            "_pcs": pcs,
        }
        if settings.corridor is not None:
            nodes = pcs.corners[1:]  # the model's nodes: where the NLP constrains the backbone
            row["corridor_inside_all_nodes"] = bool(np.all(settings.corridor.inside(nodes)))
            row["corridor_min_clearance_mm"] = 1e3 * float(np.min(settings.corridor.wall_distance(nodes)))
            # the exact arcs between the nodes are not constrained: their clearance, reported
            row["corridor_min_clearance_between_nodes_mm"] = 1e3 * float(np.min(settings.corridor.wall_distance(pcs.backbone[1:])))
        if cosserat is not None:
            exact = cosserat.solve(actuation, problem.loads, guess=pcs.unknowns[: cosserat.n_unknowns], robot=robot)
            gap = float(np.linalg.norm(exact.tip_position - pcs.tip_position))
            row.update({"cosserat_converged": exact.converged,
                        "cosserat_tip_error_mm": 1e3 * float(np.linalg.norm(exact.tip_position - target)),
                        "cosserat_pcs_gap_mm": 1e3 * gap,
                        "cosserat_pcs_gap_percent": 100.0 * gap / exact.arc_length[-1], "_cosserat": exact})
        rows.append(row)
        if progress is not None:
            progress()
    return rows


def _bar(total, label, enabled):
    if not enabled or tqdm is None:
        return None
    return tqdm(total=total, desc=label, leave=False)


def ipopt_row(label: str, result: dict, rows: list[dict]) -> dict:
    errors = np.array([r["pcs_tip_error_mm"] for r in rows])
    row = {
        "nlp": label, "return_status": result["return_status"], "stop_rule_met": result["stop_reason"],
        "statuses": " / ".join(result.get("statuses", [result["return_status"]])),
        "iterations": result.get("iterations_total", result["iterations"]),
        "first_reached_iteration": result["first_reached_iteration"],
        "time_s": result.get("ipopt_time_total_s", result["time_s"]),
        "cpu_time_s": result["cpu_time_s"],
        "callback_time_s": result.get("callback_time_total_s", result["callback_time_s"]),
        "objective": result["objective"],
        "targets_reached_0.1mm": int(np.sum(errors <= 1e3 * REACH_TOLERANCE)),
        "targets": len(rows),
        "max_verified_error_mm": float(errors.max()),
        "min_stability_margin": float(result["stability_margins"].min()),
        "stability_targets": " ".join(str(k) for k in result.get("stability_targets", [])) or "none",
    }
    if rows and "cosserat_pcs_gap_mm" in rows[0]:
        row["max_cosserat_gap_mm"] = float(max(r["cosserat_pcs_gap_mm"] for r in rows))
    hess, jac = result["timing"].get("t_wall_nlp_hess_l", 0.0), result["timing"].get("t_wall_nlp_jac_g", 0.0)
    row["hessian_share_percent"] = 100 * hess / max(result["time_s"], 1e-12)
    row["jacobian_share_percent"] = 100 * jac / max(result["time_s"], 1e-12)
    return row


def _draw_robots(ax, rows, color, label):
    from ctr_casadi.apps.figures import MODEL_COLORS

    del MODEL_COLORS
    for j, row in enumerate(rows):
        backbone = 1e3 * row["_pcs"].backbone
        ax.plot(backbone[:, 0], backbone[:, 1], backbone[:, 2], color=color, lw=1, label=label if j == 0 else None)
        if "_cosserat" in row:
            cos = 1e3 * row["_cosserat"].backbone
            ax.plot(cos[:, 0], cos[:, 1], cos[:, 2], color="C1", lw=0.7, ls="--", label="Cosserat" if j == 0 else None)


def plot_shapes(problem: DesignProblem, rows_fixed: list[dict], rows_free: list[dict], path) -> None:
    from ctr_casadi.apps.figures import new_figure, save_figure, set_equal_3d

    targets = 1e3 * problem.settings.targets()
    fig = new_figure(11, 5)
    for column, (rows, title) in enumerate(((rows_fixed, "Table 2 design (best reachable)"), (rows_free, "optimized design"))):
        ax = fig.add_subplot(1, 2, column + 1, projection="3d")
        _draw_robots(ax, rows, "C0", "PCS (verified cold solve)")
        ax.scatter(targets[:, 0], targets[:, 1], targets[:, 2], color="red", marker="x", s=40, label="targets")
        set_equal_3d(ax, np.vstack([1e3 * r["_pcs"].backbone for r in rows] + [targets]))
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
    save_figure(fig, path)


def _tube_surface(corridor: Corridor, count: int = 40, around: int = 24):
    centre = corridor.centreline(count)
    tangents = np.gradient(centre, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    b = corridor.binormal()
    normals = np.cross(b, tangents)
    phi = np.linspace(0, 2 * np.pi, around)
    r = corridor.radius
    surface = centre[:, None, :] + r * (np.cos(phi)[None, :, None] * normals[:, None, :] + np.sin(phi)[None, :, None] * b)
    return surface


def plot_corridor(problem: DesignProblem, rows: list[dict], path) -> None:
    from ctr_casadi.apps.figures import new_figure, save_figure, set_equal_3d

    corridor = problem.settings.corridor
    targets = 1e3 * problem.settings.targets()
    surface = 1e3 * _tube_surface(corridor)
    fig = new_figure(12, 5.5)
    for column, view in enumerate(("3d", "xz")):
        ax = fig.add_subplot(1, 2, column + 1, projection="3d" if view == "3d" else None)
        everything = [targets, surface.reshape(-1, 3)]
        if view == "3d":
            ax.plot_wireframe(surface[:, :, 0], surface[:, :, 1], surface[:, :, 2], color="0.6", lw=0.3)
        else:
            centre = 1e3 * corridor.centreline(60)
            normal = np.cross(corridor.binormal(), np.gradient(centre, axis=0))
            normal /= np.linalg.norm(normal, axis=1, keepdims=True)
            for sign in (1, -1):
                wall = centre + sign * 1e3 * corridor.radius * normal
                ax.plot(wall[:, 0], wall[:, 2], color="0.4", lw=1.0, label="corridor wall" if sign == 1 else None)
        for j, row in enumerate(rows):
            backbone = 1e3 * row["_pcs"].backbone
            everything.append(backbone)
            kwargs = dict(color="C0", lw=1, label="optimized robot (verified cold solve)" if j == 0 else None)
            if view == "3d":
                ax.plot(backbone[:, 0], backbone[:, 1], backbone[:, 2], **kwargs)
            else:
                ax.plot(backbone[:, 0], backbone[:, 2], **kwargs)
                ax.plot(backbone[:, 0], backbone[:, 2], ".", color="C0", ms=2)
        if view == "3d":
            ax.scatter(targets[:, 0], targets[:, 1], targets[:, 2], color="red", marker="x", s=40, label="targets")
            set_equal_3d(ax, np.vstack(everything))
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            ax.set_zlabel("z [mm]")
        else:
            ax.scatter(targets[:, 0], targets[:, 2], color="red", marker="x", s=40, label="targets")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("z [mm]")
            ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="upper left")
        ax.set_title("access corridor and optimized robot" + (" (x-z, nodes dotted)" if view == "xz" else ""), fontsize=9)
    save_figure(fig, path)


def log_corridor_rerun(problem: DesignProblem, rows: list[dict], path) -> None:
    """Every verified robot shape (one step each) with the corridor and the targets, to an .rrd."""
    import rerun as rr

    from ctr_casadi.apps.rerun_logging import RerunLogger, RerunSink

    corridor = problem.settings.corridor
    robot = problem.robot_of(np.asarray(rows[0]["_design"]))
    logger = RerunLogger(robot, RerunSink.save(path), application_id="ctr_casadi_design_corridor")
    logger.recording.log("robot/corridor", rr.LineStrips3D([corridor.centreline(80)], radii=corridor.radius,
                                                          colors=[(160, 160, 160, 90)]), static=True)
    logger.recording.log("robot/corridor_exit", rr.Points3D([corridor.exit_point()], radii=corridor.radius,
                                                           colors=[(120, 120, 120)]), static=True)
    logger.recording.log("robot/targets", rr.Points3D(problem.settings.targets(), radii=0.0008, colors=[(220, 0, 0)]),
                         static=True)
    logger.log_sequence([r["_pcs"] for r in rows], stability_margins=[r["stability_margin"] for r in rows])
    logger.close()


def design_rows(problem: DesignProblem, result: dict) -> list[dict]:
    lower, upper = problem.design_bounds()
    names = [f"kappa_{i + 1} [1/m]" for i in range(3)] + [f"Lc_{i + 1} [mm]" for i in range(3)]
    out = []
    for j, name in enumerate(names):
        row = {"parameter": name, "table2_start": problem.table2_design[j], "optimum": result["design"][j],
               "lower_bound": lower[j], "upper_bound": upper[j]}
        if j < 3:
            row["strain_at_optimum_percent"] = 100 * result["design"][j] * problem.outer_diameters[j] / 2
        out.append(row)
    return out


def _clean(value):
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items() if not str(k).startswith("_")}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def build_summary(problem: DesignProblem) -> dict:
    return {tag: b.summary() for tag, b in problem.builds.items()}


def run_default(args, settings, fixed_max_iter, started) -> dict:
    problem = DesignProblem(settings)
    bar = _bar(settings.initial_samples, "starting actuations", not args.no_progress)
    t0 = time.perf_counter()
    actuation_start, unknowns_start = problem.initial_guess(progress=(lambda n: bar.update(n)) if bar else None)
    sampling_time = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    fixed = copy.copy(problem)  # the same model and kernel build, another iteration limit
    fixed.settings = replace(settings, max_iter=fixed_max_iter, settle_tip_motion=1e-6)
    result_fixed = fixed.optimize(problem.table2_design, actuation_start, unknowns_start, free_design=False)
    result_free = problem.optimize(problem.table2_design, actuation_start, unknowns_start, free_design=True)
    cosserat = cc.CosseratModel(problem.base_robot, steps_per_segment=COSSERAT_STEPS, point_force_slots=0)
    K = settings.target_count
    bar = _bar(2 * K, "verification", not args.no_progress)
    t0 = time.perf_counter()
    rows_fixed = verify(problem, result_fixed, cosserat, (lambda: bar.update(1)) if bar else None)
    rows_free = verify(problem, result_free, cosserat, (lambda: bar.update(1)) if bar else None)
    verification_time = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    columns = [c for c in rows_free[0] if not c.startswith("_")]
    write_table(rows_free, args.output / "targets_optimized", columns, "Optimized design: every target verified")
    write_table(rows_fixed, args.output / "targets_table2", columns, "Table 2 design: best reachable (NLP with the design fixed)")
    write_table(design_rows(problem, result_free), args.output / "design", title="Design: Table 2 start and optimum")
    ipopt_rows = [ipopt_row("Table 2 design fixed", result_fixed, rows_fixed), ipopt_row("design free", result_free, rows_free)]
    write_table(ipopt_rows, args.output / "ipopt", title="IPOPT runs")
    t0 = time.perf_counter()
    plot_shapes(problem, rows_fixed, rows_free, args.output / "shapes.png")
    figure_time = time.perf_counter() - t0
    return {
        "case": "targets", "target_set": settings.target_set,
        "pieces_per_section": settings.pieces_per_section, "tip_force_N": list(settings.tip_force),
        "stability_floor": settings.stability_floor, "strain_limit": settings.strain_limit,
        "hessian": settings.hessian, "mu_strategy": settings.mu_strategy, "threads": settings.threads,
        "stopping_rule": STOPPING_RULE if settings.stop_rule else "off (IPOPT's own convergence test)",
        "targets_m": settings.targets().tolist(),
        "table2_design": problem.table2_design.tolist(),
        "optimized_design": result_free["design"].tolist(),
        "ipopt": ipopt_rows,
        "verified_pcs_errors_mm": [r["pcs_tip_error_mm"] for r in rows_free],
        "verified_pcs_converged": [bool(r["pcs_converged"]) for r in rows_free],
        "cosserat_pcs_gap_mm": [r["cosserat_pcs_gap_mm"] for r in rows_free],
        "cosserat_converged": [bool(r["cosserat_converged"]) for r in rows_free],
        "table2_best_errors_mm": [r["pcs_tip_error_mm"] for r in rows_fixed],
        "stability_margins_first_solve": result_free["first_solve_margins"].tolist(),
        "stability_targets": result_free["stability_targets"],
        "timing_s": {"sampling": sampling_time, "ipopt_fixed_design": result_fixed["ipopt_time_total_s"],
                     "ipopt_free_design": result_free["ipopt_time_total_s"], "verification": verification_time,
                     "figures": figure_time},
        "builds": build_summary(problem),
    }


def run_corridor(args, settings, started) -> dict:
    settings = replace(settings, corridor=Corridor(), target_set="corridor")
    problem = DesignProblem(settings)
    t0 = time.perf_counter()
    actuation_start, unknowns_start = problem.initial_guess()
    sampling_time = time.perf_counter() - t0
    result = problem.optimize(problem.table2_design, actuation_start, unknowns_start, free_design=True)
    cosserat = cc.CosseratModel(problem.base_robot, steps_per_segment=COSSERAT_STEPS, point_force_slots=0)
    rows = verify(problem, result, cosserat)
    start_rows = verify(problem, {**result, "design": problem.table2_design, "actuation_variables": actuation_start,
                                  "tips": np.zeros_like(result["tips"]), "tip_errors_m": np.zeros(len(rows)),
                                  "stability_margins": np.zeros(len(rows))}, None)
    for row in rows:
        row["_design"] = result["design"]
    columns = [c for c in rows[0] if not c.startswith("_")]
    write_table(rows, args.output / "corridor_targets", columns, "Corridor case: every target verified")
    write_table(design_rows(problem, result), args.output / "corridor_design", title="Corridor case: design")
    ipopt_rows = [ipopt_row("corridor, design free", result, rows)]
    write_table(ipopt_rows, args.output / "corridor_ipopt", title="Corridor case: IPOPT")
    plot_corridor(problem, rows, args.output / "corridor.png")
    log_corridor_rerun(problem, rows, str(args.output / "corridor.rrd"))
    return {
        "case": "corridor", "corridor": _clean(settings.corridor.__dict__),
        "pieces_per_section": settings.pieces_per_section, "targets_m": settings.targets().tolist(),
        "table2_design": problem.table2_design.tolist(), "optimized_design": result["design"].tolist(),
        "stopping_rule": STOPPING_RULE if settings.stop_rule else "off",
        "ipopt": ipopt_rows,
        "verified_pcs_errors_mm": [r["pcs_tip_error_mm"] for r in rows],
        "verified_pcs_converged": [bool(r["pcs_converged"]) for r in rows],
        "corridor_inside_all_nodes": [bool(r["corridor_inside_all_nodes"]) for r in rows],
        "corridor_min_clearance_mm": [r["corridor_min_clearance_mm"] for r in rows],
        "start_inside_all_nodes": [bool(r["corridor_inside_all_nodes"]) for r in start_rows],
        "cosserat_pcs_gap_mm": [r["cosserat_pcs_gap_mm"] for r in rows],
        "nlp_corridor_max": result["corridor_max"],
        "stability_targets": result["stability_targets"],
        "timing_s": {"sampling": sampling_time, "ipopt": result["ipopt_time_total_s"]},
        "builds": build_summary(problem),
    }


def run_scale(args, settings, started) -> dict:
    counts = [int(c) for c in args.scale_counts.split(",")]
    rows = []
    for target_set in ("ring", "random"):
        for K in counts:
            t0 = time.perf_counter()
            s = replace(settings, target_count=K, target_set=target_set)
            problem = DesignProblem(s)
            actuation_start, unknowns_start = problem.initial_guess()
            result = problem.optimize(problem.table2_design, actuation_start, unknowns_start, free_design=True)
            checks = verify(problem, result, None)
            errors = np.array([r["pcs_tip_error_mm"] for r in checks])
            rows.append({
                "target_set": target_set, "targets": K, "hessian": s.hessian, "mu_strategy": s.mu_strategy,
                "iterations": result["iterations_total"], "first_reached_iteration": result["first_reached_iteration"],
                "ipopt_time_s": result["ipopt_time_total_s"], "ipopt_cpu_s": result["cpu_time_s"],
                "total_time_s": time.perf_counter() - t0,
                "reached_0.1mm": int(np.sum(errors <= 1e3 * REACH_TOLERANCE)), "max_verified_error_mm": float(errors.max()),
                "status": " / ".join(result["statuses"]), "stop_rule_met": result["stop_reason"],
                "stability_targets": " ".join(map(str, result["stability_targets"])) or "none",
                "min_margin": float(result["stability_margins"].min()),
            })
            write_table(rows, args.output / "scale", title="Design NLP at scale (every target verified by a cold solve)")
    return {"case": "scale", "rows": rows, "pieces_per_section": settings.pieces_per_section}


def main(argv=None) -> dict:
    """Run the study; returns a summary dict (also written as summary.json / scale / corridor)."""
    started = time.perf_counter()
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    settings, fixed_max_iter = settings_for(args)
    if args.scale:
        summary, name = run_scale(args, settings, started), "scale_summary.json"
    elif args.corridor:
        summary, name = run_corridor(args, settings, started), "corridor_summary.json"
    else:
        summary, name = run_default(args, settings, fixed_max_iter, started), "summary.json"
    summary["quick"] = bool(args.quick)
    summary["environment"] = environment_note()
    summary["study_time_s"] = time.perf_counter() - started
    summary = _clean(summary)
    (args.output / name).write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
