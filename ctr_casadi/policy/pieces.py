"""What the solve, its fallback ramps and the warm step share: the fast_newton rootfinder on a
model's residual (``rootfinder``), one graph evaluation judged at a point (``outputs_at``,
``_judged``: residual, det sign, status), the short-circuiting switch every stage is built of
(``short_circuit``), and the names and inputs of the generated Functions.
"""

from __future__ import annotations

import casadi as ca

from ..models.base import ShapeModel
from ..numerics.convergence import symbolic_is_converged, symbolic_residual_norm
from ..numerics.status import SolveStatus, status_expression
from .det_sign import det_sign
from .settings import CodegenSettings


#: Outputs of ``<name>_solve_tip`` (what batches and controllers need).
SOLVE_TIP_OUTPUTS = ("z", "tip_position", "tip_rotation", "residual_norm", "converged", "status", "invalid_input_bits")
#: Graph outputs the solve returns under their own names (the others are model extras).
_GRAPH_OUTPUTS = ("residual", "tip_position", "tip_rotation", "states")


# --- pieces the solve and the warm step share ---------------------------------------------
def rootfinder(model: ShapeModel, settings: CodegenSettings, max_iter: int | None = None) -> ca.Function:
    """The fast_newton rootfinder on the model's residual (one per model and tolerance, max_iter
    (default ``settings.max_iter``), derivative directions: the solve and the warm step share it,
    and so share its C)."""
    cache = model.__dict__.setdefault("_codegen_rootfinders", {})
    max_iter = settings.max_iter if max_iter is None else int(max_iter)
    key = (settings.tolerance, max_iter, settings.derivative_directions)
    if key not in cache:
        # one name per iteration count: the solve and its ramp's corrector sit in one C file
        suffix = "" if max_iter == CodegenSettings().max_iter else f"_{max_iter}"
        cache[key] = ca.rootfinder(
            model.name + "_fast_newton" + suffix,
            "fast_newton",
            model.graph_with_directions(settings.derivative_directions, residual_only=True),
            # abstolStep = 0: stop on the residual only, the one convergence rule (numerics.convergence).
            # error_on_fail=False: in the virtual machine a failed solve must come back flagged, as in C.
            {"abstol": settings.tolerance, "abstolStep": 0.0, "max_iter": max_iter, "error_on_fail": False},
        )
    return cache[key]


def evaluate_graph(graph: ca.Function, tolerance: float, z, q, w, p):
    """One graph evaluation at z: (named outputs, max-abs residual, converged flag)."""
    outputs = graph.call({"z": z, "q": q, "w": w, "p": p})
    norm = symbolic_residual_norm(outputs["residual"], z)
    return outputs, norm, symbolic_is_converged(norm, tolerance)


def short_circuit(names: tuple[str, str, str], inputs: list, run_outputs: list, kept: list,
                  placeholder: str, keep_extra: tuple = ()) -> ca.Function:
    """``switch(flag, *inputs, *kept)``: returns ``kept`` (+ ``keep_extra``) if flag is true, else
    ``run_outputs`` (a function of ``inputs``), computed only then (``Function.conditional``).

    ``names`` = (switch, run, keep) Function names; the kept values pass through placeholders
    ``<placeholder>_<k>`` of their shapes."""
    switch_name, run_name, keep_name = names
    placeholders = [ca.MX.sym(f"{placeholder}_{k}", v.sparsity()) for k, v in enumerate(kept)]
    run = ca.Function(run_name, [*inputs, *placeholders], list(run_outputs))
    keep = ca.Function(keep_name, [*inputs, *placeholders], placeholders + list(keep_extra))
    return ca.Function.conditional(switch_name, [run], keep)


def solve_inputs(graph: ca.Function):
    """Fresh symbols (z0, q, w, p) of the graph's input shapes."""
    return tuple(ca.MX.sym(name, graph.sparsity_in(k)) for k, name in enumerate(("z0", "q", "w", "p")))


def design_input(model: ShapeModel, settings: CodegenSettings, p):
    """What the graph gets as p: the robot's design as constants when specialized, else ``p``."""
    return ca.DM(model.robot.design_vector()) if settings.specialize else p


def signature(settings: CodegenSettings, q, w, p, **after_p) -> tuple[list, list]:
    """(inputs, names) of a generated Function: q, w, p (unless specialized), then ``after_p``."""
    items = [("q", q), ("w", w)] + ([] if settings.specialize else [("p", p)]) + list(after_p.items())
    return [value for _, value in items], [name for name, _ in items]


def function_prefix(model: ShapeModel, settings: CodegenSettings) -> str:
    """Name prefix of a model's generated Functions (``_spec`` when p is embedded)."""
    return model.name + ("_spec" if settings.specialize else "")


# --- the solve ----------------------------------------------------------------------------
def output_names(graph: ca.Function) -> list[str]:
    """Outputs of ``<name>_solve`` before ``load_continuation``."""
    extras = [k for k in graph.name_out() if k not in _GRAPH_OUTPUTS]
    return ["z", "tip_position", "tip_rotation", "backbone", "states"] + extras + ["residual_norm", "converged"]


def outputs_at(model: ShapeModel, tolerance: float, z, q, w, p) -> list:
    """Everything the solve returns (``output_names``), from one graph evaluation at the result z."""
    outputs, norm, converged = evaluate_graph(model.graph, tolerance, z, q, w, p)
    backbone = outputs["states"][model.state_layout.position, :]
    extras = [outputs[k] for k in model.graph.name_out() if k not in _GRAPH_OUTPUTS]
    return [z, outputs["tip_position"], outputs["tip_rotation"], backbone, outputs["states"], *extras, norm, converged]


def _unloaded(model: ShapeModel, w):
    """w with every force, moment and acceleration zeroed (the point-force locations kept)."""
    return w * ca.DM(1.0 - model.load_layout.force_mask())


def _snapped(fold):
    """1 where a snap happened: its fold's load fraction is a number in [0, 1], not nan (every
    comparison with nan is false; ``fold == fold`` would be simplified to 1 by CasADi)."""
    return fold >= 0


def _sign_unless_known(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """``sign(known, value, z, q, w, p)``: ``value`` where ``known`` is 1, else the det sign of the
    Jacobian at z (short-circuit: the Jacobian only then). One Function per model and settings."""
    cache = model.__dict__.setdefault("_codegen_known_signs", {})
    key = (settings.tolerance, settings.derivative_directions)
    if key not in cache:
        inputs = [ca.MX.sym(n, model.graph.sparsity_in(k)) for k, n in enumerate(("z", "q", "w", "p"))]
        jacobian = rootfinder(model, settings).get_function("jac_g_x")(*inputs)[0]
        name = model.name + "_det_sign_unless_known"
        switch = short_circuit((name + "_switch", name + "_jacobian", name + "_known"), inputs, [det_sign(jacobian)],
                               [ca.MX.sym("value")], "sign")
        known, value = ca.MX.sym("known"), ca.MX.sym("value")
        cache[key] = ca.Function(name, [known, value, *inputs], [switch(known, *inputs, value)])
    return cache[key]


def _judged(model: ShapeModel, settings: CodegenSettings, z, q, w, p, ramp_failed=0, snapped=0,
            known_sign=None) -> list:
    """``outputs_at`` z with ``converged`` replaced by (converged, status): the det sign of the
    Jacobian at z (a factorization, ``det_sign``) against ``model.reference_det_sign``; a stable
    root reached past a snap is SNAPPED. ``known_sign`` = (flag, sign): where flag is 1 the det
    sign at this very z, q, w is already known (the load ramp's last root test) and no Jacobian is
    evaluated."""
    outputs = outputs_at(model, settings.tolerance, z, q, w, p)
    *rest, norm, residual_ok = outputs
    if known_sign is None:
        sign = det_sign(rootfinder(model, settings).get_function("jac_g_x")(z, q, w, p)[0])
    else:
        sign = _sign_unless_known(model, settings)(*known_sign, z, q, w, p)
    sign_ok = sign == model.reference_det_sign
    status = status_expression(0, norm < ca.inf, residual_ok, sign_ok, ramp_failed, snapped)
    return [*rest, norm, status == int(SolveStatus.CONVERGED), status]
