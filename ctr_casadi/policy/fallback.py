"""The solve's fallback from the unloaded robot: its root (solved from zeros; where that fails, the
tube rotations ramped in from the untwisted robot), the load ramp from it (``ramp``), on the
model's coarse twin first with the polish on the model, and, with ``after_fold="snap"``, the
snap past a fold of the load path. Each stage is a short-circuiting conditional: only a solve
that needs it pays for it.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from ..models.base import ShapeModel
from ..numerics.status import SolveStatus
from .pieces import _judged, _snapped, _unloaded, rootfinder, short_circuit, solve_inputs
from .broyden import is_root, quasi_newton_from_start
from .ramp import ramp_function, root_test
from .settings import CodegenSettings


def _untwisted(model: ShapeModel, q):
    """q with every alpha set to alpha_1 (no relative rotation: the easy start of the rotation ramp)."""
    n = model.n_tubes
    return ca.vertcat(ca.repmat(q[0], n, 1), q[n:])


def _unloaded_root(model: ShapeModel, settings: CodegenSettings, z0, q, w_free, p, ramp: ca.Function):
    """The start of the load ramp: Broyden's method (then fast_newton if it missed,
    ``policy.broyden``) on the unloaded robot ``w_free`` from z0 and the Jacobian there; if that
    does not converge (a robot near a snap of its own), the tube rotations ramped in from the
    untwisted robot (``_untwisted``, solved from z0) by the same ramp and polished at q
    (short-circuit: only a failed unloaded solve pays). Returns (z, converged, rootfinder calls,
    whether the rotation ramp ran)."""
    solve = rootfinder(model, settings)
    # Broyden from zeros on the Jacobian there: 4-6 residuals against 3-4 Newton iterations' Jacobians
    z_free = quasi_newton_from_start(model, settings, solve)(z0, q, w_free, p)
    # the convergence flag alone: the ramp's start evaluates the Jacobian there anyway (det sign, tangent)
    free_ok = is_root(model, settings, z_free, q, w_free, p)
    inputs = [ca.MX.sym("z", z0.sparsity()), ca.MX.sym("q", q.sparsity()), ca.MX.sym("w", w_free.sparsity()),
              ca.MX.sym("p", p.sparsity())]
    z_s, q_s, w_s, p_s = inputs
    q_easy = _untwisted(model, q_s)
    z_easy = solve(z_s, q_easy, w_s, p_s)
    easy_ok = is_root(model, settings, z_easy, q_easy, w_s, p_s)
    z_turned, turned, stages, *_ = ramp(z_easy, q_easy, q_s, w_s, w_s, p_s)
    z_polished = solve(z_turned, q_s, w_s, p_s)
    polished_ok = is_root(model, settings, z_polished, q_s, w_s, p_s)
    rotated = [z_polished, ca.logic_and(ca.logic_and(easy_ok, turned), polished_ok), 3 + stages, ca.MX(1)]
    names = (model.name + "_rotation_switch", model.name + "_rotation_ramp", model.name + "_rotation_skip")
    switch = short_circuit(names, inputs, rotated, [inputs[0], ca.MX(1), ca.MX(1), ca.MX(0)], "free")
    z_free, free_ok, solves, ran = switch(free_ok, z0, q, w_free, p, z_free, ca.MX(1), ca.MX(1), ca.MX(0))
    return z_free, free_ok, solves, ran


#: The kicks of the snap (``SolverSettings.after_fold="snap"``): the last root before the fold is
#: moved by these multiples of (1 + max|z|) along the branch's unit tangent before Newton looks
#: for the root the robot lands on; the first that converges on the stable det sign counts.
SNAP_KICKS = (0.02, 0.1, 0.3, 1.0)


def _snap(model: ShapeModel, settings: CodegenSettings, ramp: ca.Function, z_fold, t_fold, tangent, q, w0, w1, p):
    """Past a fold of the load ramp from w0 to w1 (its last root ``z_fold`` at ``t_fold``, the
    branch's ``tangent`` there): the load just past the fold (t_fold + ``min_continuation_step``),
    Newton from ``z_fold`` kicked along the unit tangent by ``SNAP_KICKS`` until one lands on a root
    with the reference det sign, then the ramp from there to w1. Returns (z at the end, reached,
    rootfinder calls, the det sign at the end: the second ramp's): reached only if a kick landed
    and the second ramp got to w1."""
    solve = rootfinder(model, settings)
    test = solve.get_function("jac_g_x")
    t_snap = ca.fmin(1, t_fold + settings.min_continuation_step)
    w_snap = w0 + t_snap * (w1 - w0)
    direction = tangent / ca.fmax(ca.norm_inf(tangent), 1e-300)
    scale = 1 + ca.norm_inf(z_fold)
    landed, z_land, calls = ca.MX(0), z_fold, ca.MX(0)
    for kick in SNAP_KICKS:  # unrolled: 4 candidates, each its own short rootfinder call
        z_try = solve(z_fold + kick * scale * direction, q, w_snap, p)
        ok, sign, _ = root_test(test, settings.tolerance, z_try, q, w_snap, p)
        good = ca.logic_and(ca.logic_not(landed), ca.logic_and(ok, sign == model.reference_det_sign))
        z_land, landed, calls = ca.if_else(good, z_try, z_land), ca.logic_or(landed, good), calls + 1
    z_end, reached, stages, _, _, _, sign = ramp(z_land, q, q, w_snap, w1, p)
    return (ca.if_else(landed, z_end, z_fold), ca.logic_and(landed, reached), calls + ca.if_else(landed, stages, 0),
            sign)


def unrejected_stages(settings: CodegenSettings) -> int:
    """Stage attempts of a load ramp from t = 0 that no stage rejected: the step schedule of
    ``policy.ramp`` (first step 1 / ``continuation_steps``, then 1.5 times the last, capped at
    what is left), with the same floating-point operations as the generated ramp."""
    t, dt, stages = 0.0, 1.0 / settings.continuation_steps, 0
    while t < 1:
        t, stages = min(1.0, t + dt), stages + 1
        if t < 1:
            dt = min(1.5 * dt, 1 - t)
    return stages


def _ramped(model: ShapeModel, settings: CodegenSettings, z0, q, w, p):
    """The unloaded robot's root (``_unloaded_root``), then the adaptive load ramp
    (``codegen.ramp``) from it if it converged (short-circuit); with ``after_fold="snap"``, a ramp
    that meets a fold goes on by ``_snap`` (short-circuit). Returns (z at the end of the ramp,
    reached: the unloaded solve converged and the ramp got to the full load, rootfinder calls:
    the unloaded solves and the ramps' stage solves, whether the rotation ramp ran, the fold's
    load fraction: nan without a snap, the det sign at the end where reached: the last ramp's)."""
    solve = rootfinder(model, settings)
    jacobian_and_residual = solve.get_function("jac_g_x")
    corrector = rootfinder(model, settings, max_iter=settings.corrector_max_iter)
    ramp = ramp_function(model, settings, corrector, jacobian_and_residual)
    w_free = _unloaded(model, w)
    z_free, free_ok, free_solves, rotated = _unloaded_root(model, settings, z0, q, w_free, p, ramp)
    inputs = [ca.MX.sym("z", z0.sparsity()), ca.MX.sym("q", q.sparsity()), ca.MX.sym("w", w.sparsity()),
              ca.MX.sym("p", p.sparsity())]
    z_s, q_s, w_s, p_s = inputs
    z_end, reached, solves, t_end, tangent, folded, sign = ramp(z_s, q_s, q_s, _unloaded(model, w_s), w_s, p_s)
    outputs = [z_end, reached, solves, ca.MX(float("nan")), sign]
    if settings.after_fold == "snap":  # only a ramp stopped by a fold (not by its stage budget) snaps
        fold = [ca.MX.sym("z_fold", z0.sparsity()), ca.MX.sym("t_fold"), ca.MX.sym("tangent", z0.sparsity()),
                ca.MX.sym("solves")]
        snapped = _snap(model, settings, ramp, fold[0], fold[1], fold[2], q_s, _unloaded(model, w_s), w_s, p_s)
        names = (model.name + "_snap_switch", model.name + "_snap_run", model.name + "_snap_skip")
        # the fold's load fraction only where the snap landed and reached the full load
        run = [snapped[0], snapped[1], fold[3] + snapped[2], ca.if_else(snapped[1], fold[1], float("nan")),
               snapped[3]]
        switch = short_circuit(names, [*inputs, *fold], run, outputs, "ramped")
        outputs = list(switch(ca.logic_not(folded), *inputs, z_end, t_end, tangent, solves, *outputs))
    names = (model.name + "_ramp_switch", model.name + "_ramp_run", model.name + "_ramp_skip")
    switch = short_circuit(names, inputs, outputs, [inputs[0], ca.MX(0), ca.MX(0), ca.MX(float("nan")), ca.MX(0)],
                           "start")
    z_end, reached, solves, fold, sign = switch(ca.logic_not(free_ok), z_free, q, w, p, z_free, ca.MX(0), ca.MX(0),
                                                ca.MX(float("nan")), ca.MX(0))
    return z_end, ca.logic_and(free_ok, reached), free_solves + solves, rotated, fold, sign


def _ramp_on_model(model: ShapeModel, settings: CodegenSettings, z0, q, w, p) -> list:
    """``_ramped`` on the model itself, then fast_newton at the full load unless the ramp reached it
    (its last stage's root test was at exactly (q, w): the end is a root there): ``_judged`` outputs,
    BRANCH_CHANGED where the unloaded solve or the ramp failed (SNAPPED where it snapped), then
    the rootfinder calls, whether the rotation ramp ran and the fold's load fraction."""
    z_end, reached, solves, rotated, fold, sign = _ramped(model, settings, z0, q, w, p)
    # a ramp that reached the full load ended with a root test at exactly (z_end, q, w): z_end is
    # the root, its det sign the ramp's, and neither fast_newton nor the judgement needs a Jacobian
    inputs = solve_inputs(model.graph)
    names = (model.name + "_final_switch", model.name + "_final_newton", model.name + "_final_kept")
    final = short_circuit(names, inputs, [rootfinder(model, settings)(*inputs)], [inputs[0]], "reached")
    z = final(reached, z_end, q, w, p, z_end)
    judged = _judged(model, settings, z, q, w, p, ramp_failed=ca.logic_not(reached), snapped=_snapped(fold),
                     known_sign=(reached, sign))
    return [*judged, solves + 1, rotated, fold]


def _load_ramp(model: ShapeModel, settings: CodegenSettings, z0, q, w, p) -> list:
    """The fallback: ``_ramp_on_model``, or, with a coarse twin (``ShapeModel.continuation_model``,
    ``settings.coarse_continuation``), ``_ramped`` on the twin and its root polished on the model
    by Broyden's method from the model's Jacobian there (then fast_newton of at most
    ``corrector_max_iter`` iterations if it missed; ``_polish``). The ramp on the model itself
    then runs only if the polish does not count: not CONVERGED (the det sign included), farther
    than ``max_polish_distance`` (1 + max|z_coarse|) from the twin's root, or not run at all: the
    twin's ramp fell short, or, where the twin has an extra-stage limit, its solve was not smooth
    (its rotation ramp ran, its load ramp snapped or needed more extra stage attempts than
    ``twin_max_extra_stages`` or the twin's ``twin_extra_stage_limit`` allow) (short-circuit).
    The last two outputs: the rootfinder calls of every ramp and polish that ran, and whether a
    rotation ramp ran."""
    twin = model.continuation_model if settings.coarse_continuation else None
    if twin is None:
        return _ramp_on_model(model, settings, z0, q, w, p)
    # with an extra-stage limit the twin's ramp gets the budget a smooth ramp may use
    # (unrejected_stages + the limit): a ramp that needs more has met a sharp turn of its load
    # path and would not count, so it stops there and the model's own ramp starts at once (a PCS
    # twin ramp past a near-fork can take tens of attempts: 20 at #71)
    limit = settings.twin_max_extra_stages if settings.twin_max_extra_stages is not None else twin.twin_extra_stage_limit
    if limit is not None:
        budget = min(unrejected_stages(settings) + limit, settings.max_continuation_solves)
        twin_settings = dataclasses.replace(settings, max_continuation_solves=budget)
    else:
        twin_settings = settings
    z_coarse, coarse_reached, twin_solves, twin_rotated, twin_fold, _ = _ramped(twin, twin_settings, z0, q, w, p)
    # the polish only where it can count: the twin's ramp reached the full load (within its
    # budget), and, with a limit, without a rotation ramp or a snap; elsewhere the model's own
    # ramp runs at once (short-circuit)
    eligible = coarse_reached
    if limit is not None:
        eligible = ca.logic_and(eligible, ca.logic_not(ca.logic_or(twin_rotated, _snapped(twin_fold))))
    polished, counts = _polish(model, settings, eligible, z_coarse, q, w, p, twin_fold)
    inputs = solve_inputs(model.graph)
    names = (model.name + "_twin_switch", model.name + "_twin_fallback", model.name + "_twin_keep")
    *on_model, model_solves, model_rotated, model_fold = _ramp_on_model(model, settings, *inputs)
    switch = short_circuit(names, inputs, [*on_model, model_fold, model_solves, model_rotated], [*polished, twin_fold],
                           "twin", keep_extra=(ca.MX(0), ca.MX(0)))
    *judged, fold, model_solves, model_rotated = switch(counts, z0, q, w, p, *polished, twin_fold)
    return [*judged, twin_solves + eligible + model_solves, ca.fmax(twin_rotated, model_rotated), fold]


def _polish(model: ShapeModel, settings: CodegenSettings, eligible, z_coarse, q, w, p, fold) -> tuple[list, ca.MX]:
    """Where ``eligible``: the twin's root ``z_coarse`` polished on the model by Broyden's method
    from the model's Jacobian there (one Jacobian, not one per Newton iteration; then
    fast_newton of ``corrector_max_iter`` iterations if it missed), judged (SNAPPED where the
    twin's ramp snapped, ``fold``), and whether it counts: CONVERGED or SNAPPED and no farther
    than ``max_polish_distance`` (1 + max|z_coarse|) from the twin's root. Elsewhere nothing is
    evaluated (short-circuit): NaN outputs that do not count. Returns (judged outputs, counts)."""
    inputs = [ca.MX.sym("z_coarse", z_coarse.sparsity()), *(ca.MX.sym(n, v.sparsity()) for n, v in
                                                               (("q", q), ("w", w), ("p", p))), ca.MX.sym("fold")]
    z_s, q_s, w_s, p_s, fold_s = inputs
    polish = quasi_newton_from_start(model, settings, rootfinder(model, settings, max_iter=settings.corrector_max_iter))
    polished = _judged(model, settings, polish(z_s, q_s, w_s, p_s), q_s, w_s, p_s, snapped=_snapped(fold_s))
    moved = ca.norm_inf(polished[0] - z_s)
    status = polished[-1]
    counts = ca.logic_and(ca.logic_or(status == int(SolveStatus.CONVERGED), status == int(SolveStatus.SNAPPED)),
                          moved <= settings.max_polish_distance * (1 + ca.norm_inf(z_s)))
    skipped = [ca.MX(ca.DM.nan(v.sparsity())) for v in polished] + [ca.MX(0)]
    names = (model.name + "_polish_switch", model.name + "_polish_run", model.name + "_polish_skip")
    switch = short_circuit(names, inputs, [*polished, counts], skipped, "polish")
    *outputs, counts = switch(ca.logic_not(eligible), z_coarse, q, w, p, fold, *skipped)
    return outputs, counts
