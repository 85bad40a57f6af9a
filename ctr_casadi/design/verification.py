"""The independent verification of a design: at every target's actuation, with the optimized
robot, a cold PCS ``model.solve`` (the NLP's model, solved from scratch, not from the NLP's
unknowns) and a cold Cosserat solve (the exact model); the corridor checked at the model's nodes.
(``DesignSettings.cosserat_start`` "pcs" starts the Cosserat solve from the PCS unknowns instead.)
One row per target (plain numbers; the solutions under the private keys ``_pcs``, ``_cosserat``).
"""

from __future__ import annotations

import numpy as np

from ..models.cosserat import CosseratModel


def cosserat_model(problem) -> CosseratModel | None:
    """The verifying Cosserat model of a problem (None if its settings skip it)."""
    s = problem.settings
    if not s.verify_cosserat:
        return None
    return CosseratModel(problem.robot, steps_per_segment=s.cosserat_steps,
                         point_force_slots=len(problem.loads.point_forces))


def _corridor_columns(corridor, pcs) -> dict:
    nodes = pcs.corners[1:]  # the model's nodes: where the NLP constrains the backbone
    return {"corridor_inside_all_nodes": bool(np.all(corridor.inside(nodes))),
            "corridor_min_clearance_mm": 1e3 * float(np.min(corridor.wall_distance(nodes))),
            # the exact arcs between the nodes are not constrained: their clearance, reported
            "corridor_min_clearance_between_nodes_mm": 1e3 * float(np.min(corridor.wall_distance(pcs.backbone[1:])))}


def _cosserat_columns(cosserat, actuation, problem, robot, target, pcs) -> dict:
    guess = pcs.unknowns[: cosserat.n_unknowns] if problem.settings.cosserat_start == "pcs" else None
    exact = cosserat.solve(actuation, problem.loads, guess=guess, robot=robot)
    gap = float(np.linalg.norm(exact.tip_position - pcs.tip_position))
    return {"cosserat_converged": bool(exact.converged),
            "cosserat_tip_error_mm": 1e3 * float(np.linalg.norm(exact.tip_position - target)),
            "cosserat_pcs_gap_mm": 1e3 * gap,
            "cosserat_pcs_gap_percent": 100.0 * gap / exact.arc_length[-1], "_cosserat": exact}


def verify(problem, result: dict, cosserat: CosseratModel | None = None, progress=None) -> list[dict]:
    """One row per target: the cold PCS (and Cosserat) solves at the NLP's actuations and design."""
    robot = problem.robot_of(result["design"])
    rows = []
    for k, target in enumerate(problem.targets):
        actuation = problem.actuation_of(result["actuation_variables"][k])
        pcs = problem.model.solve(actuation, problem.loads, robot=robot)
        row = {
            "target": k, "x_mm": 1e3 * target[0], "y_mm": 1e3 * target[1], "z_mm": 1e3 * target[2],
            "nlp_tip_error_mm": 1e3 * result["tip_errors_m"][k],
            "pcs_converged": bool(pcs.converged),
            "pcs_tip_error_mm": 1e3 * float(np.linalg.norm(pcs.tip_position - target)),
            "pcs_vs_nlp_mm": 1e3 * float(np.linalg.norm(pcs.tip_position - result["tips"][k])),
            "stability_margin": float(result["stability_margins"][k]),
            "stability_row": k in result.get("stability_targets", []),
            "alpha_deg": " ".join(f"{np.degrees(a):.1f}" for a in actuation.alpha),
            "beta_mm": " ".join(f"{1e3 * b:.2f}" for b in actuation.beta),
            "_pcs": pcs,
        }
        if problem.corridor is not None:
            row.update(_corridor_columns(problem.corridor, pcs))
        if cosserat is not None:
            row.update(_cosserat_columns(cosserat, actuation, problem, robot, target, pcs))
        rows.append(row)
        if progress is not None:
            progress()
    return rows


def reached(row: dict, tolerance: float) -> bool:
    """The row's cold PCS solve converged within ``tolerance`` [m] of its target, its Cosserat
    solve (if any) converged, and its backbone is in the corridor (if any)."""
    ok = row["pcs_converged"] and row["pcs_tip_error_mm"] <= 1e3 * tolerance
    ok = ok and row.get("cosserat_converged", True) and row.get("corridor_inside_all_nodes", True)
    return bool(ok)
