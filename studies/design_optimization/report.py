"""What the design study reports: the independent verification of every optimized target (cold
PCS solve, Cosserat solve from it, corridor at the model's nodes), the rows of the IPOPT, design
and scale tables, and the plain-JSON summary.
"""

from __future__ import annotations

import numpy as np

#: Verified PCS tip error that counts as "reached" [m].
REACH_TOLERANCE = 1e-4


def verify(problem, result: dict, cosserat: cc.CosseratModel | None, progress=None) -> list[dict]:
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


def ipopt_row(label: str, result: dict, rows: list[dict]) -> dict:
    """One row of the IPOPT table: IPOPT's status as it is, the stopping rule's verdict, counts,
    times (wall; CPU of this process, every thread), verified errors, margins, cost shares."""
    errors = np.array([r["pcs_tip_error_mm"] for r in rows])
    row = {
        "nlp": label, "return_status": result["return_status"], "stop_rule_met": result["stop_reason"],
        "statuses": " / ".join(result.get("statuses", [result["return_status"]])),
        "iterations": result.get("iterations_total", result["iterations"]),
        "first_reached_iteration": result["first_reached_iteration"],
        "time_s": result.get("ipopt_time_total_s", result["time_s"]),
        "cpu_time_s": result.get("cpu_time_total_s", result["cpu_time_s"]),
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


def design_rows(problem, result: dict) -> list[dict]:
    """Start, optimum, bounds (and strain) of every design parameter."""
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


def clean(value):
    """``value`` as plain JSON types, without the private ``_`` entries (solutions)."""
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items() if not str(k).startswith("_")}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def build_summary(problem) -> dict:
    """What each kernel build was (backend, library, built now or cached, compile time)."""
    return {tag: b.summary() for tag, b in problem.builds.items()}


def scale_row(settings, result: dict, checks: list[dict], total_time_s: float, start: str) -> dict:
    """One row of the scale table (a free-design solve of one target set)."""
    errors = np.array([r["pcs_tip_error_mm"] for r in checks])
    return {
        "target_set": settings.target_set, "targets": settings.target_count, "start": start,
        "hessian": settings.hessian, "mu_strategy": settings.mu_strategy,
        "alpha_bound_deg": round(float(np.degrees(settings.rotation_bound)), 3), "max_iter": settings.max_iter,
        "iterations": result["iterations_total"], "first_reached_iteration": result["first_reached_iteration"],
        "ipopt_time_s": result["ipopt_time_total_s"], "ipopt_cpu_s": result["cpu_time_total_s"],
        "total_time_s": total_time_s,
        "reached_0.1mm": int(np.sum(errors <= 1e3 * REACH_TOLERANCE)), "max_verified_error_mm": float(errors.max()),
        "status": " / ".join(result["statuses"]), "stop_rule_met": result["stop_reason"],
        "stability_targets": " ".join(map(str, result["stability_targets"])) or "none",
        "min_margin": float(result["stability_margins"].min()),
    }
