"""The generated solve: CasADi's ``fast_newton`` rootfinder on the model's residual and the solve
Functions built on it, ``<name>_solve`` and ``<name>_solve_tip``.

First the inputs: ``layout.validity`` (the same Function as the Python encode) gives
``invalid_input_bits``; if any is set nothing is solved and the status is INVALID_INPUT
(short-circuit). ``fast_newton`` is the only rootfinder of casadi 3.8 that can be code-generated,
and it does not report failure. So every solve evaluates the graph and the Jacobian once more at
its own result and reports the max-abs residual (THE convergence rule of
``ctr_casadi.numerics.convergence``), the sign of det(dr/dz) from a factorization (``det_sign``)
against ``model.reference_det_sign``, and from them the ``status`` (``numerics.status``);
``converged`` is status == CONVERGED.

If that first solve fails or finds a loaded root on the unstable branch, a short-circuiting
fallback solves the unloaded robot from the guess and follows the load with the adaptive ramp of
``policy.ramp``), then polishes at the full load; on the
model's coarse twin first where it has one (``_load_ramp``). The unloaded
solve of the fallback starts from the cold guess (zeros), not from z0. On a cold start (input
``cold_start`` nonzero: z0 is ignored) under a load number above ``cold_start_load_number``, the
first solve is skipped (not computed) and the fallback runs directly; the ``load_continuation``
output says it was used, and a ramp that fell short is BRANCH_CHANGED.

With ``chord_iterations`` > 0 a chord Newton (one Jacobian at the guess) runs first, and the
fast_newton path above only if the chord misses the tolerance or the stable branch.
"""

from __future__ import annotations

import casadi as ca

from ..layout.validity import validity_function
from ..models.base import ShapeModel
from ..numerics.convergence import symbolic_all_finite
from ..numerics.status import SolveStatus
from .fallback import _load_ramp
from .pieces import (SOLVE_TIP_OUTPUTS, _judged, _unloaded, design_input, function_prefix, output_names, rootfinder,
                     short_circuit, signature, solve_inputs)
from .settings import CodegenSettings


def _newton_then_ramp(model: ShapeModel, settings: CodegenSettings, z0, q, w, p, cold) -> list:
    """fast_newton from z0, then (if it failed, or found a loaded root on the unstable branch) the
    load ramp, whose unloaded solve starts from the cold guess (zeros: a guess for the loaded
    problem is a poor one for the unloaded robot); on a cold start (``cold`` nonzero) under a
    large load the ramp only (direct Newton from zero can converge to an unstable, looped
    equilibrium). Returns ``output_names`` + [load_continuation, status, solves,
    fold_load_fraction]. Both are
    short-circuiting conditionals: a converged first solve pays nothing for the ramp, a cold
    heavy one nothing for the first solve."""
    if not settings.load_continuation_stages:
        first = _judged(model, settings, rootfinder(model, settings)(z0, q, w, p), q, w, p)
        return [*first[:-1], ca.MX(0), first[-1], ca.MX(1), ca.MX(float("nan"))]
    inputs = solve_inputs(model.graph)
    # Cold start under a large load: follow the load instead of trusting direct Newton.
    heavy = model.load_number_function(q, w, p) > settings.cold_start_load_number
    skip_first = ca.logic_and(cold != 0, heavy)
    direct = _judged(model, settings, rootfinder(model, settings)(inputs[0], *inputs[1:]), *inputs[1:])
    # what a skipped first solve "returns": not converged, so the ramp runs
    skipped = [ca.MX(ca.DM.nan(v.sparsity())) for v in direct[:-2]] + [ca.MX(0), ca.MX(int(SolveStatus.ITERATION_LIMIT))]
    names = (model.name + "_direct_switch", model.name + "_direct", model.name + "_direct_skip")
    first = list(short_circuit(names, inputs, direct, [], "skip", keep_extra=skipped)(skip_first, z0, q, w, p))
    loaded = ca.norm_inf(w - _unloaded(model, w)) > 0
    use_first = ca.logic_or(first[-1] == int(SolveStatus.CONVERGED),
                            ca.logic_and(ca.logic_not(loaded), first[-1] == int(SolveStatus.UNSTABLE)))
    names = (model.name + "_fallback", model.name + "_load_continuation", model.name + "_keep")
    cold_guess = ca.DM.zeros(z0.sparsity())
    *ramp, rotated, fold = _load_ramp(model, settings, cold_guess, *inputs[1:])
    # load_continuation: 1 the load ramp ran, 2 the rotation ramp before it too
    *rest, load_continuation, status, solves, fold = _or_fallback(names, inputs, [*ramp, fold], 1 + rotated, first,
                                                                  use_first, (z0, q, w, p))
    return [*rest, load_continuation, status, solves + ca.logic_not(skip_first), fold]


def _or_fallback(names, inputs, fallback: list, fallback_flag, first: list, use_first, args) -> list:
    """``first`` (judged outputs, status last) with load_continuation 0 if ``use_first``, else
    ``fallback`` (a function of ``inputs``, computed only then; judged outputs, status, then its
    rootfinder calls and fold load fraction) with ``fallback_flag``, the switch called on
    ``args``; returns ``output_names`` + [load_continuation, status, the fallback's rootfinder
    calls (0 if it did not run), its fold load fraction (nan)]."""
    *fallback, solves, fold = fallback
    # the flag, count and fold go after the status in both branches, then the flag moves before it
    switch = short_circuit(names, inputs, [*fallback, fallback_flag, solves, fold], first, "first",
                           keep_extra=(ca.MX(0), ca.MX(0), ca.MX(float("nan"))))
    *rest, status, load_continuation, solves, fold = switch(use_first, *args, *first)
    return [*rest, load_continuation, status, solves, fold]


def _chord_then_newton(model: ShapeModel, settings: CodegenSettings, z0, q, w, p, cold) -> list:
    """Chord Newton first (one Jacobian at the guess, then residual-only steps with it); if that
    misses the tolerance or the stable branch, or on a cold start (whose rule is the direct
    solve's), ``_newton_then_ramp`` from z0 (short-circuit)."""
    residual_nd = model.graph_with_directions(settings.derivative_directions, residual_only=True)
    inputs = solve_inputs(model.graph)
    newton = ca.Function(model.name + "_newton_path", [*inputs, cold],
                         _newton_then_ramp(model, settings, *inputs, cold))
    residual0 = residual_nd(z0, q, w, p)
    jacobian0 = ca.jacobian(residual_nd(z0, q, w, p), z0)
    z = z0 - ca.solve(jacobian0, residual0)
    for _ in range(settings.chord_iterations - 1):
        z = z - ca.solve(jacobian0, residual_nd(z, q, w, p))
    chord = _judged(model, settings, z, q, w, p)
    names = (model.name + "_chord_switch", model.name + "_chord_fallback", model.name + "_chord_keep")
    *fallback, load_continuation, status, solves, fold = newton(*inputs, cold)
    # the chord is a warm start's shortcut: a cold start keeps the cold-start rule (no direct root from zero)
    use_chord = ca.logic_and(chord[-2], cold == 0)
    return _or_fallback(names, [*inputs, cold], [*fallback, status, solves, fold], load_continuation, chord, use_chord,
                        (z0, q, w, p, cold))


def solve_settings(settings: CodegenSettings) -> CodegenSettings:
    """``settings`` with every field but the policy's (``SolverSettings``) and ``specialize`` at
    its default: the key under which two libraries (or the solve and the warm steps' full-solve
    stage) share one solve Function."""
    return CodegenSettings(**vars(settings.solver_settings()), specialize=settings.specialize)


def _invalid_outputs(outputs: list, z0, names: list) -> list:
    """What an invalid input returns: the guess as z, NaN everywhere else, residual_norm inf,
    converged 0, load_continuation / stage / chord_steps / solves 0 or -1, status INVALID_INPUT
    (nothing is solved)."""
    fixed = {"z": z0, "residual_norm": ca.MX(ca.inf), "converged": ca.MX(0), "load_continuation": ca.MX(0),
             "stage": ca.MX(-1), "chord_steps": ca.MX(-1), "solves": ca.MX(0),
             "status": ca.MX(int(SolveStatus.INVALID_INPUT))}
    return [fixed[name] if name in fixed else ca.MX(ca.DM.nan(v.sparsity())) for name, v in zip(names, outputs)]


def _validated(model: ShapeModel, settings: CodegenSettings, result: list, names: list, z0, q, w, p, p_sym,
               *more, label: str = "solve"):
    """``result`` (a function of z0, q, w, p_sym and ``more``) behind the one validator: computed
    only if ``layout.validity`` finds nothing wrong with (q, w, p), else ``_invalid_outputs``.
    Returns (outputs, invalid_input_bits)."""
    bits = validity_function(model.n_tubes, model.point_force_slots)(q, w, p)
    args = [z0, q, w, p_sym, *more]
    prefix = f"{function_prefix(model, settings)}_{label}"
    valid = ca.Function(prefix + "_valid_inputs", args, result)
    invalid = ca.Function(prefix + "_invalid_inputs", args, _invalid_outputs(result, z0, names))
    switch = ca.Function.conditional(prefix + "_validity_switch", [valid], invalid)
    # called with the design the graph gets (constants when specialized: no free p)
    return list(switch(bits != 0, z0, q, w, p, *more)), bits


def _finite_or_start(model: ShapeModel, settings: CodegenSettings, result: list, names: list, z_start, q, w, p) -> list:
    """``result`` (``names``: the solve's outputs) if its z, tip and residual are finite; else (the iterate diverged:
    no line search in fast_newton) the outputs at the solve's start ``z_start`` (the guess, or
    zeros), judged there (BRANCH_CHANGED if the load ramp ran), with the result's
    load_continuation and solves: never a non-finite shape (short-circuit: computed only then)."""
    at = {name: k for k, name in enumerate(names)}
    finite = symbolic_all_finite(result[at["z"]], result[at["tip_position"]], result[at["residual_norm"]])
    inputs = [ca.MX.sym("z_start", z_start.sparsity()), *list(solve_inputs(model.graph))[1:],
              ca.MX.sym("load_continuation"), ca.MX.sym("solves"), ca.MX.sym("fold")]
    start = _judged(model, settings, inputs[0], *inputs[1:4], ramp_failed=inputs[4])
    # output_names, load_continuation, status, solves, fold_load_fraction
    fallback = [*start[:-1], inputs[4], start[-1], inputs[5], inputs[6]]
    label = function_prefix(model, settings) + "_diverged"
    switch = short_circuit((label + "_switch", label + "_start", label + "_result"), inputs, fallback, result, "result")
    return list(switch(finite, z_start, q, w, p, result[at["load_continuation"]], result[at["solves"]],
                       result[at["fold_load_fraction"]], *result))


def solve_functions(model: ShapeModel, settings: CodegenSettings | None = None) -> dict[str, ca.Function]:
    """The fast_newton solve Functions of ``model`` (cached on the model per ``solve_settings``).

    Returns {"solve": ..., "solve_tip": ...}; with ``settings.specialize`` their inputs are
    (q, w, z0, cold_start), else (q, w, p, z0, cold_start). ``cold_start`` nonzero is the cold
    start (z0 ignored: ``model.solve(guess=None)``); 0 makes z0 a guess, whatever its values (an
    all-zero z0 included). Both return ``status`` (``numerics.status.SolveStatus``) and
    ``invalid_input_bits`` (``layout.validity.InvalidInput``); ``solve`` also ``solves``, the
    rootfinder calls it made (the direct solve, the unloaded solves, the ramp's stages, the polish).
    """
    settings = solve_settings(settings or CodegenSettings())
    cache = model.__dict__.setdefault("_codegen_solve_functions", {})
    if settings not in cache:
        z0, q, w, p_sym = solve_inputs(model.graph)
        cold_start = ca.MX.sym("cold_start")
        p = design_input(model, settings, p_sym)
        path = _chord_then_newton if settings.chord_iterations else _newton_then_ramp
        names = output_names(model.graph) + ["load_continuation", "status", "solves", "fold_load_fraction"]
        # a cold start ignores z0: it starts from the cold guess (zeros, ShapeModel.default_guess)
        z_start = ca.if_else(cold_start != 0, ca.DM.zeros(z0.sparsity()), z0) if z0.numel() else z0
        # the path on symbols (the chord differentiates with respect to its start), called at z_start
        start_sym, cold_sym = ca.MX.sym("z_start", z0.sparsity()), ca.MX.sym("cold")
        q_sym, w_sym, p_path = ca.MX.sym("q", q.sparsity()), ca.MX.sym("w", w.sparsity()), ca.MX.sym("p", p.sparsity())
        path_function = ca.Function(function_prefix(model, settings) + "_policy", [start_sym, q_sym, w_sym, p_path, cold_sym],
                                    path(model, settings, start_sym, q_sym, w_sym, p_path, cold_sym))
        solved = _finite_or_start(model, settings, list(path_function(z_start, q, w, p, cold_start)), names,
                                  z_start, q, w, p)
        result, bits = _validated(model, settings, solved, names, z0, q, w, p, p_sym, cold_start)
        inputs, in_names = signature(settings, q, w, p_sym, z0=z0, cold_start=cold_start)
        *result, solves, fold = result
        names, result = names[:-2] + ["invalid_input_bits", "solves", "fold_load_fraction"], result + [bits, solves, fold]
        prefix = function_prefix(model, settings)
        named = dict(zip(names, result))
        cache[settings] = {
            "solve": ca.Function(prefix + "_solve", inputs, result, in_names, names),
            "solve_tip": ca.Function(prefix + "_solve_tip", inputs, [named[k] for k in SOLVE_TIP_OUTPUTS], in_names,
                                     list(SOLVE_TIP_OUTPUTS)),
        }
    return cache[settings]
