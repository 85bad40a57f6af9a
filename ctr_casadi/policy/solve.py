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
from ..numerics.convergence import symbolic_all_finite, symbolic_is_converged, symbolic_residual_norm
from ..numerics.status import SolveStatus, status_expression
from .det_sign import det_sign
from .ramp import ramp_function, root_test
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


def _judged(model: ShapeModel, settings: CodegenSettings, z, q, w, p, ramp_failed=0) -> list:
    """``outputs_at`` z with ``converged`` replaced by (converged, status): the det sign of the
    Jacobian at z (a factorization, ``det_sign``) against ``model.reference_det_sign``."""
    outputs = outputs_at(model, settings.tolerance, z, q, w, p)
    *rest, norm, residual_ok = outputs
    jacobian = rootfinder(model, settings).get_function("jac_g_x")(z, q, w, p)[0]
    sign_ok = det_sign(jacobian) == model.reference_det_sign
    status = status_expression(0, norm < ca.inf, residual_ok, sign_ok, ramp_failed)
    return [*rest, norm, status == int(SolveStatus.CONVERGED), status]


def _untwisted(model: ShapeModel, q):
    """q with every alpha set to alpha_1 (no relative rotation: the easy start of the rotation ramp)."""
    n = model.n_tubes
    return ca.vertcat(ca.repmat(q[0], n, 1), q[n:])


def _unloaded_root(model: ShapeModel, settings: CodegenSettings, z0, q, w_free, p, ramp: ca.Function):
    """The start of the load ramp: fast_newton on the unloaded robot ``w_free`` from z0; if that
    does not converge (a robot near a snap of its own), the tube rotations ramped in from the
    untwisted robot (``_untwisted``, solved from z0) by the same ramp and polished at q
    (short-circuit: only a failed unloaded solve pays). Returns (z, converged, rootfinder calls,
    whether the rotation ramp ran)."""
    solve = rootfinder(model, settings)
    jacobian_and_residual = solve.get_function("jac_g_x")
    z_free = solve(z0, q, w_free, p)
    free_ok, _, _ = root_test(jacobian_and_residual, settings.tolerance, z_free, q, w_free, p)
    inputs = [ca.MX.sym("z", z0.sparsity()), ca.MX.sym("q", q.sparsity()), ca.MX.sym("w", w_free.sparsity()),
              ca.MX.sym("p", p.sparsity())]
    z_s, q_s, w_s, p_s = inputs
    q_easy = _untwisted(model, q_s)
    z_easy = solve(z_s, q_easy, w_s, p_s)
    easy_ok, _, _ = root_test(jacobian_and_residual, settings.tolerance, z_easy, q_easy, w_s, p_s)
    z_turned, turned, stages = ramp(z_easy, q_easy, q_s, w_s, w_s, p_s)
    z_polished = solve(z_turned, q_s, w_s, p_s)
    polished_ok, _, _ = root_test(jacobian_and_residual, settings.tolerance, z_polished, q_s, w_s, p_s)
    rotated = [z_polished, ca.logic_and(ca.logic_and(easy_ok, turned), polished_ok), 3 + stages, ca.MX(1)]
    names = (model.name + "_rotation_switch", model.name + "_rotation_ramp", model.name + "_rotation_skip")
    switch = short_circuit(names, inputs, rotated, [inputs[0], ca.MX(1), ca.MX(1), ca.MX(0)], "free")
    z_free, free_ok, solves, ran = switch(free_ok, z0, q, w_free, p, z_free, ca.MX(1), ca.MX(1), ca.MX(0))
    return z_free, free_ok, solves, ran


def _ramped(model: ShapeModel, settings: CodegenSettings, z0, q, w, p):
    """The unloaded robot's root (``_unloaded_root``), then the adaptive load ramp
    (``policy.ramp``) from it if it converged (short-circuit). Returns (z at the end of the ramp,
    reached: the unloaded solve converged and the ramp got to the full load, rootfinder calls:
    the unloaded solves and the ramps' stage solves, whether the rotation ramp ran)."""
    solve = rootfinder(model, settings)
    jacobian_and_residual = solve.get_function("jac_g_x")
    corrector = rootfinder(model, settings, max_iter=settings.corrector_max_iter)
    ramp = ramp_function(model, settings, corrector, jacobian_and_residual)
    w_free = _unloaded(model, w)
    z_free, free_ok, free_solves, rotated = _unloaded_root(model, settings, z0, q, w_free, p, ramp)
    inputs = [ca.MX.sym("z", z0.sparsity()), ca.MX.sym("q", q.sparsity()), ca.MX.sym("w", w.sparsity()),
              ca.MX.sym("p", p.sparsity())]
    z_end, reached, solves = ramp(inputs[0], inputs[1], inputs[1], _unloaded(model, inputs[2]), inputs[2], inputs[3])
    names = (model.name + "_ramp_switch", model.name + "_ramp_run", model.name + "_ramp_skip")
    switch = short_circuit(names, inputs, [z_end, reached, solves], [inputs[0], ca.MX(0), ca.MX(0)], "start")
    z_end, reached, solves = switch(ca.logic_not(free_ok), z_free, q, w, p, z_free, ca.MX(0), ca.MX(0))
    return z_end, ca.logic_and(free_ok, reached), free_solves + solves, rotated


def _ramp_on_model(model: ShapeModel, settings: CodegenSettings, z0, q, w, p) -> list:
    """``_ramped`` on the model itself, then fast_newton at the full load: ``_judged`` outputs,
    BRANCH_CHANGED where the unloaded solve or the ramp failed, then the rootfinder calls and
    whether the rotation ramp ran."""
    z_end, reached, solves, rotated = _ramped(model, settings, z0, q, w, p)
    judged = _judged(model, settings, rootfinder(model, settings)(z_end, q, w, p), q, w, p,
                     ramp_failed=ca.logic_not(reached))
    return [*judged, solves + 1, rotated]


def _load_ramp(model: ShapeModel, settings: CodegenSettings, z0, q, w, p) -> list:
    """The fallback: ``_ramp_on_model``, or, with a coarse twin (``ShapeModel.continuation_model``,
    ``settings.coarse_continuation``), ``_ramped`` on the twin and its root polished on the model
    by fast_newton of at most ``corrector_max_iter`` iterations. The ramp on the model itself
    then runs only if the polish does not count: not CONVERGED (the det sign included), or
    farther than ``max_polish_distance`` (1 + max|z_coarse|) from the twin's root
    (short-circuit). The last two outputs: the rootfinder calls of every ramp and polish that ran,
    and whether a rotation ramp ran."""
    twin = model.continuation_model if settings.coarse_continuation else None
    if twin is None:
        return _ramp_on_model(model, settings, z0, q, w, p)
    z_coarse, coarse_reached, twin_solves, twin_rotated = _ramped(twin, settings, z0, q, w, p)  # same layouts
    polish = rootfinder(model, settings, max_iter=settings.corrector_max_iter)
    polished = _judged(model, settings, polish(z_coarse, q, w, p), q, w, p, ramp_failed=ca.logic_not(coarse_reached))
    moved = ca.norm_inf(polished[0] - z_coarse)
    counts = ca.logic_and(polished[-1] == int(SolveStatus.CONVERGED),
                          moved <= settings.max_polish_distance * (1 + ca.norm_inf(z_coarse)))
    inputs = solve_inputs(model.graph)
    names = (model.name + "_twin_switch", model.name + "_twin_fallback", model.name + "_twin_keep")
    switch = short_circuit(names, inputs, _ramp_on_model(model, settings, *inputs), polished, "twin",
                           keep_extra=(ca.MX(0), ca.MX(0)))
    *judged, model_solves, model_rotated = switch(counts, z0, q, w, p, *polished)
    return [*judged, twin_solves + 1 + model_solves, ca.fmax(twin_rotated, model_rotated)]


def _newton_then_ramp(model: ShapeModel, settings: CodegenSettings, z0, q, w, p, cold) -> list:
    """fast_newton from z0, then (if it failed, or found a loaded root on the unstable branch) the
    load ramp, whose unloaded solve starts from the cold guess (zeros: a guess for the loaded
    problem is a poor one for the unloaded robot); on a cold start (``cold`` nonzero) under a
    large load the ramp only (direct Newton from zero can converge to an unstable, looped
    equilibrium). Returns ``output_names`` + [load_continuation, status, solves]. Both are
    short-circuiting conditionals: a converged first solve pays nothing for the ramp, a cold
    heavy one nothing for the first solve."""
    if not settings.load_continuation_stages:
        first = _judged(model, settings, rootfinder(model, settings)(z0, q, w, p), q, w, p)
        return [*first[:-1], ca.MX(0), first[-1], ca.MX(1)]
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
    *ramp, rotated = _load_ramp(model, settings, cold_guess, *inputs[1:])
    # load_continuation: 1 the load ramp ran, 2 the rotation ramp before it too
    *rest, load_continuation, status, solves = _or_fallback(names, inputs, ramp, 1 + rotated, first, use_first,
                                                            (z0, q, w, p))
    return [*rest, load_continuation, status, solves + ca.logic_not(skip_first)]


def _or_fallback(names, inputs, fallback: list, fallback_flag, first: list, use_first, args) -> list:
    """``first`` (judged outputs, status last) with load_continuation 0 if ``use_first``, else
    ``fallback`` (a function of ``inputs``, computed only then; judged outputs, status, then its
    rootfinder calls) with ``fallback_flag``, the switch called on ``args``; returns
    ``output_names`` + [load_continuation, status, the fallback's rootfinder calls (0 if it did not
    run)]."""
    *fallback, solves = fallback
    # the flag and the count go after the status in both branches, then the flag moves before it
    switch = short_circuit(names, inputs, [*fallback, fallback_flag, solves], first, "first",
                           keep_extra=(ca.MX(0), ca.MX(0)))
    *rest, status, load_continuation, solves = switch(use_first, *args, *first)
    return [*rest, load_continuation, status, solves]


def _chord_then_newton(model: ShapeModel, settings: CodegenSettings, z0, q, w, p, cold) -> list:
    """Chord Newton first (one Jacobian at the guess, then residual-only steps with it); if that
    misses the tolerance or the stable branch, ``_newton_then_ramp`` from z0 (short-circuit)."""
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
    *fallback, load_continuation, status, solves = newton(*inputs, cold)
    return _or_fallback(names, [*inputs, cold], [*fallback, status, solves], load_continuation, chord, chord[-2],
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
              ca.MX.sym("load_continuation"), ca.MX.sym("solves")]
    start = _judged(model, settings, inputs[0], *inputs[1:4], ramp_failed=inputs[4])
    fallback = [*start[:-1], inputs[4], start[-1], inputs[5]]  # output_names, load_continuation, status, solves
    label = function_prefix(model, settings) + "_diverged"
    switch = short_circuit((label + "_switch", label + "_start", label + "_result"), inputs, fallback, result, "result")
    return list(switch(finite, z_start, q, w, p, result[at["load_continuation"]], result[at["solves"]], *result))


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
        names = output_names(model.graph) + ["load_continuation", "status", "solves"]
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
        *result, solves = result
        names, result = names[:-1] + ["invalid_input_bits", "solves"], result + [bits, solves]
        prefix = function_prefix(model, settings)
        named = dict(zip(names, result))
        cache[settings] = {
            "solve": ca.Function(prefix + "_solve", inputs, result, in_names, names),
            "solve_tip": ca.Function(prefix + "_solve_tip", inputs, [named[k] for k in SOLVE_TIP_OUTPUTS], in_names,
                                     list(SOLVE_TIP_OUTPUTS)),
        }
    return cache[settings]
