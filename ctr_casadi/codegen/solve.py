"""The generated solve: CasADi's ``fast_newton`` rootfinder on the model's residual and the solve
Functions built on it, ``<name>_solve`` and ``<name>_solve_tip``.

``fast_newton`` is the only rootfinder of casadi 3.8 that can be code-generated, and it does not
report failure. So every solve evaluates the graph once more at its own result and reports the
max-abs residual there and a ``converged`` flag, both by THE convergence rule
(``ctr_casadi.numerics.convergence``): converged iff finite and max|residual| <= tolerance.

If that first solve fails, or the guess is all zeros and the load number exceeds
``cold_start_load_number`` (the Python solve's cold-start policy: direct Newton from zero can land
on another, unstable branch), a short-circuiting fallback solves again from the guess with the
forces ramped in over ``load_continuation_stages`` fast_newton solves (unloaded first); the
``load_continuation`` output says it was used. Its result counts as converged only if every stage
converged and the sign of det(d residual / d z) at the final root equals the one at the unloaded
root (no jump to another branch). Cold PCS solves of 20 random Table 2 configurations under the
Table 3 loads: 6 / 12 / 19 of 20 converge with 8 / 16 / 32 stages, every one on the Python solve's
root (default 32; the Python solve, with adaptive steps, converges in 20).

With ``chord_iterations`` > 0 a chord Newton (one Jacobian at the guess) runs first, and the
fast_newton path above only if the chord misses the tolerance.
"""

from __future__ import annotations

import casadi as ca

from ..models.base import ShapeModel
from ..numerics.convergence import symbolic_is_converged, symbolic_residual_norm
from .settings import CodegenSettings

#: Outputs of ``<name>_solve_tip`` (what batches and controllers need).
SOLVE_TIP_OUTPUTS = ("z", "tip_position", "tip_rotation", "residual_norm", "converged")
#: Graph outputs the solve returns under their own names (the others are model extras).
_GRAPH_OUTPUTS = ("residual", "tip_position", "tip_rotation", "states")


# --- pieces the solve and the warm step share ---------------------------------------------
def rootfinder(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """The fast_newton rootfinder on the model's residual (one per model and tolerance, max_iter,
    derivative directions: the solve and the warm step share it, and so share its C)."""
    cache = model.__dict__.setdefault("_codegen_rootfinders", {})
    key = (settings.tolerance, settings.max_iter, settings.derivative_directions)
    if key not in cache:
        cache[key] = ca.rootfinder(
            model.name + "_fast_newton",
            "fast_newton",
            model.graph_with_directions(settings.derivative_directions, residual_only=True),
            # abstolStep = 0: stop on the residual only, the same criterion as the Python solver.
            # error_on_fail=False: in the virtual machine a failed solve must come back flagged, as in C.
            {"abstol": settings.tolerance, "abstolStep": 0.0, "max_iter": settings.max_iter, "error_on_fail": False},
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


def _load_ramp(model: ShapeModel, settings: CodegenSettings, z, q, w, p):
    """fast_newton along a fixed ramp of the forces from z, unloaded first; returns (final root,
    every intermediate stage converged, det sign of d residual / d z the same at the final root
    as at the unloaded one).

    A fixed ramp has no step control, so it can jump to another equilibrium branch. As in the
    Python continuation, the result counts only if every stage converged and the sign of
    det(d residual / d z) at the final root is the one at the unloaded root (the sign flips at a
    fold or on a jump between branches)."""
    solve = rootfinder(model, settings)
    jacobian_and_residual = solve.get_function("jac_g_x")
    residual_nd = model.graph_with_directions(settings.derivative_directions, residual_only=True)
    J = ca.SX.sym("J", model.n_unknowns, model.n_unknowns)
    det_sign = ca.Function(model.name + "_det_sign", [J], [ca.sign(ca.det(J))], {"cse": True})
    # Forces, moments and accelerations scale with the stage; where the point forces act does not.
    keep_forces = model.load_layout.force_mask()
    stages = settings.load_continuation_stages
    stages_ok = ca.MX(1)
    for k in range(0, stages + 1):  # k = 0: the unloaded robot first
        w_k = w * ca.DM(keep_forces * (k / stages) + (1.0 - keep_forces))
        z = solve(z, q, w_k, p)
        if k == 0:
            jacobian_0, residual_k = jacobian_and_residual(z, q, w_k, p)
            sign_0 = det_sign(ca.densify(jacobian_0))
        elif k < stages:
            residual_k = residual_nd(z, q, w_k, p)
        else:
            break  # the final stage is judged by the caller, at the full load
        stages_ok = ca.logic_and(stages_ok, symbolic_is_converged(symbolic_residual_norm(residual_k, z),
                                                                  settings.tolerance))
    sign_final = det_sign(ca.densify(jacobian_and_residual(z, q, w, p)[0]))
    return z, stages_ok, sign_0 * sign_final > 0


def _newton_then_ramp(model: ShapeModel, settings: CodegenSettings, z0, q, w, p) -> list:
    """fast_newton from z0, then (if it failed, or on a cold start under a large load) the load
    ramp from z0; returns ``output_names`` + [load_continuation]. The ramp is a short-circuiting
    conditional, so a converged first solve pays nothing for it."""
    first = outputs_at(model, settings.tolerance, rootfinder(model, settings)(z0, q, w, p), q, w, p)
    if not settings.load_continuation_stages:
        return [*first, ca.MX(0)]
    inputs = solve_inputs(model.graph)
    z, stages_ok, same_sign = _load_ramp(model, settings, *inputs)
    final = outputs_at(model, settings.tolerance, z, *inputs[1:])
    final[-1] = ca.logic_and(stages_ok, ca.logic_and(same_sign, final[-1]))
    names = (model.name + "_fallback", model.name + "_load_continuation", model.name + "_keep")
    switch = short_circuit(names, inputs, final + [ca.MX(1)], first, "first", keep_extra=(ca.MX(0),))
    # Cold start under a large load: follow the load instead of trusting direct Newton (the
    # same policy as the Python solve, with the same load number Function).
    cold = ca.norm_inf(z0) == 0 if z0.numel() else ca.MX(1)
    heavy = model.load_number_function(q, w, p) > settings.cold_start_load_number
    use_first = ca.logic_and(first[-1], ca.logic_not(ca.logic_and(cold, heavy)))
    return list(switch(use_first, z0, q, w, p, *first))


def _chord_then_newton(model: ShapeModel, settings: CodegenSettings, z0, q, w, p) -> list:
    """Chord Newton first (one Jacobian at the guess, then residual-only steps with it); if that
    misses the tolerance, ``_newton_then_ramp`` from z0 (short-circuit). Same outputs."""
    residual_nd = model.graph_with_directions(settings.derivative_directions, residual_only=True)
    inputs = solve_inputs(model.graph)
    newton = ca.Function(model.name + "_newton_path", list(inputs), _newton_then_ramp(model, settings, *inputs))
    residual0 = residual_nd(z0, q, w, p)
    jacobian0 = ca.jacobian(residual_nd(z0, q, w, p), z0)
    z = z0 - ca.solve(jacobian0, residual0)
    for _ in range(settings.chord_iterations - 1):
        z = z - ca.solve(jacobian0, residual_nd(z, q, w, p))
    chord = outputs_at(model, settings.tolerance, z, q, w, p)
    names = (model.name + "_chord_switch", model.name + "_chord_fallback", model.name + "_chord_keep")
    switch = short_circuit(names, inputs, newton(*inputs), chord, "chord", keep_extra=(ca.MX(0),))
    return list(switch(chord[-1], z0, q, w, p, *chord))


#: The ``CodegenSettings`` fields the solve Functions depend on (the others choose roles,
#: configure the warm step or the compiler).
SOLVE_FIELDS = ("tolerance", "max_iter", "specialize", "load_continuation_stages", "cold_start_load_number",
                "chord_iterations", "derivative_directions")


def solve_settings(settings: CodegenSettings) -> CodegenSettings:
    """``settings`` with every field but ``SOLVE_FIELDS`` at its default: the key under which
    two libraries (or the solve and the warm steps' full-solve stage) share one solve Function."""
    return CodegenSettings(**{name: getattr(settings, name) for name in SOLVE_FIELDS})


def solve_functions(model: ShapeModel, settings: CodegenSettings | None = None) -> dict[str, ca.Function]:
    """The fast_newton solve Functions of ``model`` (cached on the model per ``solve_settings``).

    Returns {"solve": ..., "solve_tip": ...}; with ``settings.specialize`` their inputs are
    (q, w, z0), else (q, w, p, z0).
    """
    settings = solve_settings(settings or CodegenSettings())
    cache = model.__dict__.setdefault("_codegen_solve_functions", {})
    if settings not in cache:
        z0, q, w, p_sym = solve_inputs(model.graph)
        p = design_input(model, settings, p_sym)
        path = _chord_then_newton if settings.chord_iterations else _newton_then_ramp
        *result, continued = path(model, settings, z0, q, w, p)
        inputs, in_names = signature(settings, q, w, p_sym, z0=z0)
        names = output_names(model.graph)
        prefix = function_prefix(model, settings)
        named = dict(zip(names, result))
        cache[settings] = {
            "solve": ca.Function(prefix + "_solve", inputs, result + [continued], in_names,
                                 names + ["load_continuation"]),
            "solve_tip": ca.Function(prefix + "_solve_tip", inputs, [named[k] for k in SOLVE_TIP_OUTPUTS], in_names,
                                     list(SOLVE_TIP_OUTPUTS)),
        }
    return cache[settings]
