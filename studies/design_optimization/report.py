"""What the design study reports: the rows of the IPOPT, design and scale tables, and the
plain-JSON summary. The verification of every optimized target (cold PCS and Cosserat solves,
corridor at the model's nodes) is the package's ``ctr_casadi.design.verification.verify``.
"""

from __future__ import annotations

import numpy as np

from ctr_casadi.design.verification import verify  # noqa: F401 (the study's verification)

#: Verified PCS tip error that counts as "reached" [m].
REACH_TOLERANCE = 1e-4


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
