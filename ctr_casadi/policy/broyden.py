"""Broyden's method in the generated solve: residual-only steps from a given inverse Jacobian,
updated by rank one, with fast_newton behind it for what it cannot converge (``quasi_newton``; from the exact Jacobian
at the start: ``quasi_newton_from_start``).

Why: a fast_newton iteration evaluates the Jacobian (5-9 residuals, docs/benchmark.md); where the
policy already holds the Jacobian at a nearby point (the load ramp's last accepted root, whose
inverse its tangent needs anyway; the start of an unloaded solve; the coarse twin's root before
the polish), Broyden's superlinear steps reach the tolerance for one residual each. Measured on
the load ramp of PCS order 1 / 10 pieces under the Table 3 forces: the root moves by 2-4 in
max|z| per stage, the plain chord contracts by 0.25-0.8 per step, Broyden reaches 1e-9 in 10-13
residuals, against 5-6 Newton iterations.
"""

from __future__ import annotations

import casadi as ca

from ..models.base import ShapeModel
from ..numerics.convergence import symbolic_is_converged, symbolic_residual_norm
from .det_sign import dense_inverse
from .pieces import rootfinder, short_circuit
from .settings import CodegenSettings


def broyden_function(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """``broyden(z, H, q, w, p) -> (z, converged)``: up to ``corrector_broyden_iterations``
    residual evaluations r(z), each followed by the step dz = -H r(z) unless max|r(z)| <= tolerance
    (then z is returned, converged 1), with H ~ J^-1 updated after the first by the "good"
    Broyden rank-one (Sherman-Morrison) update with the last (dz, r(z_new) - r(z)); a fold of
    short-circuiting steps (the skipped ones cost a branch). It stops, not converged, at the first
    non-finite residual (a singular H, a degenerate update dz' H y = 0: no use evaluating on).
    converged 0: the last step's iterate was not checked. One Function per model, tolerance,
    count and derivative directions (the unloaded solve, the ramp and the polish share its C)."""
    cache = model.__dict__.setdefault("_codegen_broyden_steps", {})
    key = (settings.tolerance, settings.corrector_broyden_iterations, settings.derivative_directions)
    if key in cache:
        return cache[key]
    graph = model.graph_with_directions(settings.derivative_directions, residual_only=True)
    n_z = model.n_unknowns
    n_r = graph.sparsity_out(0).nnz()
    sizes = [graph.size1_in(k) for k in (1, 2, 3)]
    n_x = n_z + 2 + n_z * n_z + n_r + n_z + 1  # z, converged, stopped, vec(H), r_prev, dz, steps taken

    def symbols():
        return ca.MX.sym("X", n_x), ca.MX.sym("c", sum(sizes))

    def split(X, c):
        k = [n_z, n_z + 2, n_z + 2 + n_z * n_z, n_z + 2 + n_z * n_z + n_r, n_x - 1]
        parts = (X[:k[0]], ca.reshape(X[k[1]:k[2]], n_z, n_z), X[k[2]:k[3]], X[k[3]:k[4]], X[k[4]])
        return parts, (c[:sizes[0]], c[sizes[0]:sizes[0] + sizes[1]], c[sizes[0] + sizes[1]:])

    name = f"{model.name}_broyden{settings.corrector_broyden_iterations}"
    X, c = symbols()
    (z, H, r_prev, dz, taken), (q, w, p) = split(X, c)
    residual = graph(z, q, w, p)
    norm = symbolic_residual_norm(residual, z)  # inf where r or z is not finite
    ok = symbolic_is_converged(norm, settings.tolerance)
    Hy = H @ (residual - r_prev)
    H_new = ca.if_else(taken > 0, H + ((dz - Hy) @ (dz.T @ H)) / (dz.T @ Hy), H)
    step = -H_new @ residual
    active = ca.Function(name + "_step", [X, c], [ca.vertcat(ca.if_else(ok, z, z + step), ok,
                                                             ca.logic_or(ok, norm == ca.inf), ca.vec(H_new),
                                                             residual, step, taken + 1)])
    X2, c2 = symbols()
    switch = ca.Function.conditional(name + "_switch", [active], ca.Function(name + "_done", [X2, c2], [X2]))
    X3, c3 = symbols()
    fold_step = ca.Function(name + "_fold_step", [X3, c3], [switch(X3[n_z + 1], X3, c3)])
    folded = fold_step.fold(settings.corrector_broyden_iterations)
    z0, Hs = ca.MX.sym("z", n_z), ca.MX.sym("H", n_z, n_z)
    qs, ws, ps = (ca.MX.sym(n, graph.sparsity_in(k)) for k, n in ((1, "q"), (2, "w"), (3, "p")))
    context = ca.repmat(ca.vertcat(qs, ws, ps), 1, settings.corrector_broyden_iterations)
    final = folded(ca.vertcat(z0, 0, 0, ca.vec(Hs), ca.DM.zeros(n_r), ca.DM.zeros(n_z), 0), context)
    cache[key] = ca.Function(name, [z0, Hs, qs, ws, ps], [final[:n_z], final[n_z]], ["z_start", "H", "q", "w", "p"],
                             ["z", "converged"])
    return cache[key]


def quasi_newton(model: ShapeModel, settings: CodegenSettings, newton: ca.Function) -> ca.Function:
    """``solve(z0, H, q, w, p) -> z``: Broyden's method (``broyden_function``) from z0 with H ~
    J^-1, and the rootfinder ``newton`` (fast_newton) from z0 only if it missed (short-circuit);
    ``newton`` alone with ``corrector_broyden_iterations = 0``. One Function per rootfinder."""
    cache = model.__dict__.setdefault("_codegen_broyden", {})
    key = (newton.name(), settings.tolerance, settings.corrector_broyden_iterations, settings.derivative_directions)
    if key in cache:
        return cache[key]
    graph, n_z = model.graph, model.n_unknowns
    inputs = [ca.MX.sym("z_pred", n_z), ca.MX.sym("H", n_z, n_z), *(ca.MX.sym(n, graph.sparsity_in(k))
                                                                   for k, n in ((1, "q"), (2, "w"), (3, "p")))]
    z_pred, H, q, w, p = inputs
    name = newton.name() + "_broyden"
    if not settings.corrector_broyden_iterations:
        cache[key] = ca.Function(name, inputs, [newton(z_pred, q, w, p)])
        return cache[key]
    z_broyden, converged = broyden_function(model, settings)(*inputs)
    names = (name + "_switch", name + "_newton", name + "_kept")
    switch = short_circuit(names, inputs, [newton(z_pred, q, w, p)], [z_broyden], "broyden")
    cache[key] = ca.Function(name, inputs, [switch(converged, *inputs, z_broyden)])
    return cache[key]


def quasi_newton_from_start(model: ShapeModel, settings: CodegenSettings, newton: ca.Function) -> ca.Function:
    """``solve(z0, q, w, p) -> z``: ``quasi_newton`` from z0 with the exact inverse Jacobian there
    (one Jacobian evaluation, the rootfinder's own); ``newton`` alone with
    ``corrector_broyden_iterations = 0`` (no Jacobian computed for it)."""
    inputs = [ca.MX.sym(n, model.graph.sparsity_in(k)) for k, n in enumerate(("z0", "q", "w", "p"))]
    z0, q, w, p = inputs
    name = newton.name() + "_from_start"
    if not settings.corrector_broyden_iterations:
        return ca.Function(name, inputs, [newton(z0, q, w, p)])
    jacobian = rootfinder(model, settings).get_function("jac_g_x")(z0, q, w, p)[0]
    inverse = dense_inverse(model.name, model.n_unknowns)(jacobian)
    return ca.Function(name, inputs, [quasi_newton(model, settings, newton)(z0, inverse, q, w, p)])


def is_root(model: ShapeModel, settings: CodegenSettings, z, q, w, p):
    """1 where max|r(z)| <= tolerance (and r finite): one residual evaluation, where a root test
    that also needs the det sign (``ramp.root_test``) pays a Jacobian."""
    graph = model.graph_with_directions(settings.derivative_directions, residual_only=True)
    return symbolic_is_converged(symbolic_residual_norm(graph(z, q, w, p), z), settings.tolerance)
