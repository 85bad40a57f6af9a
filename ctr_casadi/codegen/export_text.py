"""The words of an export (``export``): the template fields of ``templates/export/`` (the
README's function list, status table and what a zero guess does; the example's actuation and
load lines), computed from the library plan, so the text says what the generated code does."""

from __future__ import annotations

import casadi as ca

from ..description.loads import Loads
from ..description.robot import TUBE_PARAMETERS
from ..numerics.status import SolveStatus
from .plan import LibraryPlan

#: Role -> (the controller header's wrapper, what it does), in the README's order.
_ROLE_TEXT = {
    "solve": ("{name}_solve_shape",
              "the full solve with the backbone states: z, tip position and rotation, the dense state matrix "
              "(`{NAME}_STATE_*` rows, `{NAME}_N_NODES` columns), residual norm, converged, load_continuation, "
              "status, invalid_input_bits"),
    "solve_tip": ("{name}_solve_step", "the same solve without the state matrix (what a control loop calls)"),
    "jacobians": ("{name}_tip_jacobians",
                  "at a converged z: the tip-pose Jacobian J (6 x 2n: tip position, tip rotation vector vs q) "
                  "and the compliance C (6 x 6 vs the force on the innermost tube's tip and the tip moment)"),
    "warm_step": ("{name}_warm_step_call",
                  "the controller step that carries the shooting Jacobian from call to call (pass J_guess = "
                  "zeros on the first call, then the J_out of the previous one)"),
    "graph": (None, "the model graph at a given z (residual, tip, states): no solve"),
    "shooting_jacobian": (None, "d residual / d z at a given z (dense)"),
}


def _functions_text(plan: LibraryPlan) -> str:
    lines = []
    for role, (wrapper, text) in _ROLE_TEXT.items():
        if role not in plan.functions:
            continue
        symbol = plan.functions[role].name()
        call = f"`{wrapper}` (wraps `{symbol}`)" if wrapper else f"`{symbol}` (CasADi's C API only)"
        lines.append(f"- {call}: {text}".format(name=plan.name, NAME=plan.name.upper()))
    lines.append(f"- `{plan.name}_workspace_init_<role>(&ws)` / `{plan.name}_workspace_free(&ws)`: the work memory "
                 "of one function (0 = allocated); one per function and thread")
    return "\n".join(lines)


def _guess_text(plan: LibraryPlan) -> str:
    settings = plan.settings
    if not plan.model.n_unknowns:
        return "This model has no unknowns (a closed form): z0 is empty and ignored."
    if not settings.load_continuation_stages:
        return ("`cold_start` nonzero starts from zero bending moment and torsion (z0 ignored); otherwise z0 is "
                "the guess for fast_newton. This export has no load ramp (load_continuation_stages = 0): a failed "
                "solve is reported, not retried.")
    return (f"The solves take `z0` and `cold_start`. `cold_start` nonzero is a **cold start**: z0 is ignored "
            f"(it may be NULL) and the solve starts from zero bending moment and torsion (the ctr_casadi default "
            f"guess); if the load number (F l^2 / EI of the loads, the graph's own measure) exceeds "
            f"{settings.cold_start_load_number:g}, direct Newton is not tried (from zero it can converge to an "
            "unstable, looped equilibrium): the unloaded robot is solved and the load followed by the "
            f"adaptive ramp (at most {settings.load_continuation_stages} stage solves; status BRANCH_CHANGED if it "
            "falls short; load_continuation = 1). `cold_start` = 0 makes z0 a guess, whatever its values (an "
            "all-zero z0 too): it goes to fast_newton first; if that does not converge, or lands on the unstable "
            "branch under a load, the same ramp from the unloaded robot runs as the fallback.")


def readme_fields(plan: LibraryPlan) -> dict:
    """The fields of ``templates/export/README.md`` and ``CMakeLists.txt``."""
    model, settings = plan.model, plan.settings
    robot = model.robot
    specialized = (" This export is **specialized**: the design is embedded as constants and the functions take "
                   "no p; regenerate it for another robot.") if settings.specialize else ""
    return {
        "name": plan.name, "NAME": plan.name.upper(), "model": model.name, "casadi": ca.__version__,
        "model_text": f"{model.name} model", "n_tubes": model.n_tubes,
        "robot_text": f"the {model.n_tubes}-tube robot" + (f" {robot.name!r}" if robot.name else ""),
        "n_q": 2 * model.n_tubes, "n_w": model.load_layout.size, "n_p": model.design_layout.size,
        "n_z": model.n_unknowns, "n_slots": model.load_layout.point_force_slots,
        "p_width": model.design_layout.width, "tube_parameters": ", ".join(TUBE_PARAMETERS),
        "functions_text": _functions_text(plan), "guess_text": _guess_text(plan),
        "tolerance": f"{settings.tolerance:g}", "max_iter": settings.max_iter,
        "status_table": "\n".join(f"| {int(s)} | `{plan.name.upper()}_STATUS_{s.name}` | {s.reason} |"
                                  for s in SolveStatus),
        "specialized_text": specialized,
    }


def _load_lines(plan: LibraryPlan, w) -> list[str]:
    """``w[<offset macro> + k] = value;  /* what */`` for every nonzero entry of ``w``."""
    layout, up = plan.model.load_layout, plan.name.upper()
    named = []
    for tube in range(plan.model.n_tubes):
        named += [(layout.tip_force(tube).start + k, f"{up}_W_TIP_FORCE({tube}) + {k}", f"f{'xyz'[k]} at the tip "
                   f"of tube {tube} [N]") for k in range(3)]
    named += [(layout.tip_moment.start + k, f"{up}_W_TIP_MOMENT + {k}", f"m{'xyz'[k]} at the tip [N m]")
              for k in range(3)]
    for slot in range(layout.point_force_slots):
        named.append((layout.slot_position(slot), f"{up}_W_POINT_FORCE({slot})", f"s of point force {slot} [m]"))
        named += [(layout.slot_force(slot).start + k, f"{up}_W_POINT_FORCE({slot}) + {k + 1}",
                   f"f{'xyz'[k]} of point force {slot} [N]") for k in range(3)]
    named += [(layout.distributed.start + k, f"{up}_W_DISTRIBUTED + {k}", f"f{'xyz'[k]} per length [N/m]")
              for k in range(3)]
    named += [(layout.gravity.start + k, f"{up}_W_GRAVITY + {k}", f"g{'xyz'[k]} [m/s^2]") for k in range(3)]
    return [f"  w[{macro}] = {w[index]:.17g};  /* {what} */" for index, macro, what in named if w[index] != 0]


def _loads_text(loads: Loads | None) -> str:
    if loads is None or loads == Loads():
        return "none (w = 0)."
    parts = [f"tip force {tuple(f)} N on tube {i}" for i, f in sorted(loads.tip_forces.items())]
    if loads.tip_moment is not None:
        parts.append(f"tip moment {tuple(loads.tip_moment)} N m")
    parts += [f"point force {tuple(f)} N at s = {s} m" for s, f in loads.point_forces]
    if loads.distributed_force is not None:
        parts.append(f"distributed force {tuple(loads.distributed_force)} N/m")
    if loads.gravity is not None:
        parts.append(f"gravity {tuple(loads.gravity)} m/s^2")
    return "; ".join(parts) + "."


def example_fields(plan: LibraryPlan, loads: Loads | None, q, w) -> dict:
    """The fields of ``templates/export/example.c``: the readme's, the actuation ``q`` and load
    vector ``w`` (already checked by ``model.encode``)."""
    n = plan.model.n_tubes
    lines = _load_lines(plan, w)
    return {
        **readme_fields(plan),
        "actuation_text": (f"alpha = ({', '.join(f'{a:.6g}' for a in q[:n])}) rad, "
                           f"beta = ({', '.join(f'{b:.6g}' for b in q[n:])}) m."),
        "loads_text": _loads_text(loads),
        "q_values": ", ".join(f"{v:.17g}" for v in q),
        "w_lines": "\n".join(lines) if lines else "  /* no load */",
        "p_pass": "" if plan.settings.specialize else f"{plan.name}_design, ",
    }
