"""The load ramp of the solve policy: natural-parameter continuation in the load, written as a
fold of stage attempts (the one continuation loop of the package; ``model.solve`` runs it
compiled or in the VM).

Why the rules: along a smooth branch the tangent prediction's error is second order in the step
and the step first order, so a corrector that lands far from its prediction has jumped to another
branch (across two folds the det sign flips twice and the sign test alone passes it); a step
that cannot be made small enough to stay on the branch means a fold of the load path (the robot
snaps) or a fork at a symmetric actuation, where the branch followed turns unstable and which of
its two mirror images the robot takes is not decided by the model, so no side is picked.

``ramp(z_start, q0, q1, w0, w1, p) -> (z, reached, solves, t, tangent, failed, sign)`` moves the problem from (q0, w0)
(solved by z_start) to (q1, w1): the load ramp (q0 = q1: the load from the unloaded robot) and the
rotation ramp (w0 = w1: the tube rotations from the untwisted robot, ``policy.solve``). It carries

    S = [t, dt, done, failed, solves, sign0, z, dz/dt, J^-1]

through ``load_continuation_stages`` attempts (``Function.fold``: a loop in C, its size does not
grow with the count), each a short-circuiting conditional that is skipped once the ramp reached
t = 1 or failed. An attempt:

    t_next = min(1, t + dt); (q, w) = (q0, w0) + t_next (q1 - q0, w1 - w0)
    z_pred = z + (t_next - t) dz/dt                         (the exact tangent at z)
    z_try  = Broyden's method from z_pred: z <- z - H r(z), H starting at the inverse Jacobian J^-1
             of the last accepted root and updated by rank one after each step, at most
             ``corrector_broyden_iterations`` residual evaluations, stopping at the first z with
             max|r(z)| <= tolerance; if it misses, fast_newton(z_pred) with at most
             ``corrector_max_iter`` iterations (short-circuit)
    accepted iff max|r(z_try)| <= tolerance, finite, sign det(dr/dz)(z_try) == sign0 (the start's)
             and max|z_try - z_pred| <= ratio (max|z_pred - z| + floor)
    accepted: t, z, dz/dt, J^-1 = t_next, z_try, -J(z_try)^-1 dr/d(q, w) (q1 - q0, w1 - w0), J(z_try)^-1;
              dt = min(1.5 dt, 1 - t)
    rejected: dt = dt / 2, and the ramp fails once dt < ``min_continuation_step``

The first step is 1 / ``continuation_steps``. The det sign comes from a factorization
(``det_sign``), the Jacobian from the rootfinder's own Jacobian Function (the same C), dr/d(q, w)
(q1 - q0, w1 - w0) from one forward derivative of the residual graph.

Why Broyden's corrector: the root test already evaluates the exact Jacobian at every accepted
root, and the tangent inverts it; a step with that inverse costs one residual, a Newton iteration
one Jacobian (5-9 residuals, docs/benchmark.md). The load ramp's stages are long (the root moves
by 2-4 in max|z| per stage under the Table 3 forces), so the plain chord's linear rate is poor
(0.25-0.8 per step measured); the rank-one updates make it superlinear (10-13 residuals to the
tolerance per stage, against 5-6 Newton iterations). Only a stage it cannot converge pays
fast_newton's Jacobians. With ``corrector_broyden_iterations = 0`` the corrector is fast_newton
alone.
"""

from __future__ import annotations

import casadi as ca

from ..models.base import ShapeModel
from ..numerics.convergence import symbolic_all_finite, symbolic_is_converged, symbolic_residual_norm
from .det_sign import dense_inverse, det_sign
from .broyden import quasi_newton
from .settings import CodegenSettings

_STATE = ("t", "dt", "done", "failed", "solves", "sign0")

#: The corrector distance allowed on top of the ratio, relative to 1 + max|z_last| (what a
#: tangent of zero - a load that does not move the root - still lets the corrector move).
DISTANCE_FLOOR = 1e-6


def _slices(n_z: int) -> dict:
    out = {name: slice(k, k + 1) for k, name in enumerate(_STATE)}
    out["z"] = slice(len(_STATE), len(_STATE) + n_z)
    out["tangent"] = slice(len(_STATE) + n_z, len(_STATE) + 2 * n_z)
    out["inverse"] = slice(len(_STATE) + 2 * n_z, len(_STATE) + 2 * n_z + n_z * n_z)
    return out


def root_test(jacobian_and_residual: ca.Function, tolerance: float, z, q, w, p):
    """(converged flag, det sign, dr/dz) at z: one evaluation of (dr/dz, r)."""
    jacobian, residual = jacobian_and_residual(z, q, w, p)
    ok = symbolic_is_converged(symbolic_residual_norm(residual, z), tolerance)
    return ok, det_sign(jacobian), jacobian


def path_rate_function(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """``rate(z, q, w, p, dq, dw) = d residual / d(q, w) . (dq, dw)``: one forward derivative of
    the residual graph (the generated C of the graph's forward mode)."""
    graph = model.graph_with_directions(settings.derivative_directions, residual_only=True)
    z, q, w, p = (ca.MX.sym(graph.name_in(k), graph.sparsity_in(k)) for k in range(4))
    dq, dw = ca.MX.sym("dq", graph.sparsity_in(1)), ca.MX.sym("dw", graph.sparsity_in(2))
    rate = ca.jtimes(graph(z, q, w, p), ca.vertcat(q, w), ca.vertcat(dq, dw))
    return ca.Function(model.name + "_path_rate", [z, q, w, p, dq, dw], [rate])


def _tangent(inverse_jacobian, rate: ca.Function, sign, z, q, w, p, dq, dw):
    """dz/dt = -J^-1 dr/d(q, w) . (dq, dw) at a root z (module docstring) from J^-1
    (``inverse_jacobian``); zero where det J has sign 0 or the tangent is not finite (the
    predictor is then the last root, as a secant's first step). J^-1 comes from
    ``det_sign.dense_inverse``, which never fails: an MX linear solve would make a near-singular J
    abort the whole evaluation in CasADi's virtual machine."""
    tangent = -inverse_jacobian @ rate(z, q, w, p, dq, dw)
    usable = ca.logic_and(sign != 0, symbolic_all_finite(tangent))
    return ca.if_else(usable, tangent, ca.DM.zeros(z.sparsity()))


def _inf_norm(v):
    return ca.mmax(ca.fabs(v)) if v.numel() else ca.MX(0)


def _attempt(model: ShapeModel, settings: CodegenSettings, correct: ca.Function, test,
             rate: ca.Function, inverse: ca.Function) -> ca.Function:
    """One stage attempt S -> S (module docstring), skipped once done or failed."""
    n_z = model.n_unknowns
    at = _slices(n_z)
    size = at["inverse"].stop
    graph = model.graph
    n_c = 2 * graph.size1_in(1) + 2 * graph.size1_in(2) + graph.size1_in(3)

    def symbols():
        return ca.MX.sym("S", size), ca.MX.sym("c", n_c)

    def split(c):
        nq, nw = graph.size1_in(1), graph.size1_in(2)
        return c[:nq], c[nq:2 * nq], c[2 * nq:2 * nq + nw], c[2 * nq + nw:2 * nq + 2 * nw], c[2 * nq + 2 * nw:]

    S, c = symbols()
    q0, q1, w0, w1, p = split(c)
    g = {name: S[s] for name, s in at.items()}
    t, dt, z = g["t"], g["dt"], g["z"]
    t_next = ca.fmin(1, t + dt)
    z_pred = z + (t_next - t) * g["tangent"]
    # at t = 1 exactly (q1, w1), so that the last root test is the judgement's own point
    q = ca.if_else(t_next >= 1, q1, q0 + t_next * (q1 - q0))
    w = ca.if_else(t_next >= 1, w1, w0 + t_next * (w1 - w0))
    H = ca.reshape(g["inverse"], n_z, n_z)
    z_try = correct(z_pred, H, q, w, p)
    converged, sign, jacobian = test(z_try, q, w, p)
    close = _inf_norm(z_try - z_pred) <= settings.max_corrector_ratio * (
        _inf_norm(z_pred - z) + DISTANCE_FLOOR * (1 + _inf_norm(z)))
    ok = ca.logic_and(ca.logic_and(converged, sign == g["sign0"]), close)
    t_new = ca.if_else(ok, t_next, t)
    dt_new = ca.if_else(ok, ca.if_else(t_new < 1, ca.fmin(1.5 * dt, 1 - t_new), dt), dt / 2)
    done = t_new >= 1
    inverse_try = inverse(jacobian)
    tangent_try = _tangent(inverse_try, rate, sign, z_try, q, w, p, q1 - q0, w1 - w0)
    values = {"t": t_new, "dt": dt_new, "done": done,
              "failed": ca.logic_and(ca.logic_not(done), dt_new < settings.min_continuation_step),
              "solves": g["solves"] + 1, "sign0": g["sign0"], "z": ca.if_else(ok, z_try, z),
              "tangent": ca.if_else(ok, tangent_try, g["tangent"]),
              "inverse": ca.if_else(ok, ca.vec(inverse_try), g["inverse"])}
    name = model.name + "_ramp_attempt"
    active = ca.Function(name + "_active", [S, c], [ca.vertcat(*[values[k] for k in at])])
    S2, c2 = symbols()
    skip = ca.Function(name + "_skip", [S2, c2], [S2])
    switch = ca.Function.conditional(name + "_switch", [active], skip)
    S3, c3 = symbols()
    stopped = ca.logic_or(S3[at["done"]], S3[at["failed"]])
    return ca.Function(name, [S3, c3], [switch(stopped, S3, c3)])


def ramp_function(model: ShapeModel, settings: CodegenSettings, corrector: ca.Function,
                  jacobian_and_residual: ca.Function) -> ca.Function:
    """``ramp(z_start, q0, q1, w0, w1, p) -> (z, reached, solves, t, tangent, failed, sign)``
    (module docstring: the last accepted root, whether it is at t = 1, the stage solves, its t and
    its tangent, whether the step fell below ``min_continuation_step``: a fold or fork, not an
    exhausted stage budget, and the det sign of the start, which every accepted root keeps: the
    det sign at the last root);
    ``corrector`` is fast_newton with ``corrector_max_iter`` iterations, ``jacobian_and_residual``
    (z, q, w, p) -> (dr/dz, r)."""
    cache = model.__dict__.setdefault("_codegen_ramps", {})
    key = settings.solver_settings()
    if key in cache:
        return cache[key]

    def test(z, q, w, p):
        return root_test(jacobian_and_residual, settings.tolerance, z, q, w, p)

    rate, inverse = path_rate_function(model, settings), dense_inverse(model.name, model.n_unknowns)
    attempt = _attempt(model, settings, quasi_newton(model, settings, corrector), test, rate, inverse)
    folded = attempt.fold(settings.load_continuation_stages)
    graph, n_z = model.graph, model.n_unknowns
    z_start = ca.MX.sym("z_start", n_z)
    q0, q1 = ca.MX.sym("q0", graph.sparsity_in(1)), ca.MX.sym("q1", graph.sparsity_in(1))
    w0, w1 = ca.MX.sym("w0", graph.sparsity_in(2)), ca.MX.sym("w1", graph.sparsity_in(2))
    p = ca.MX.sym("p", graph.sparsity_in(3))
    _, sign0, jacobian0 = test(z_start, q0, w0, p)
    inverse0 = inverse(jacobian0)
    tangent0 = _tangent(inverse0, rate, sign0, z_start, q0, w0, p, q1 - q0, w1 - w0)
    start = ca.vertcat(0, 1.0 / settings.continuation_steps, 0, 0, 0, sign0, z_start, tangent0, ca.vec(inverse0))
    context = ca.repmat(ca.vertcat(q0, q1, w0, w1, p), 1, settings.load_continuation_stages)
    final = folded(start, context)
    at = _slices(n_z)
    cache[key] = ca.Function(model.name + "_ramp", [z_start, q0, q1, w0, w1, p],
                             [final[at["z"]], final[at["done"]], final[at["solves"]], final[at["t"]],
                              final[at["tangent"]], final[at["failed"]], final[at["sign0"]]],
                             ["z_start", "q0", "q1", "w0", "w1", "p"],
                             ["z", "reached", "solves", "t", "tangent", "failed", "sign"])
    return cache[key]
