"""The controller step that carries the shooting Jacobian from call to call: ``<name>_warm_step``.

A controller on a smooth path solves a nearby problem at every tick. Re-using the previous
call's Jacobian J (d residual / d z) costs one LU/QR and one residual evaluation per chord step
instead of a Jacobian per Newton iteration; the step falls back to a fresh Jacobian, then to the
full generated solve from the guess, then to the cold solve (from z = 0), only when the cheaper
stage misses the tolerance.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca

from ..models.base import ShapeModel
from .settings import CodegenSettings
from ..numerics.status import SolveStatus, status_expression
from .det_sign import dense_inverse, det_sign
from .pieces import design_input, evaluate_graph, function_prefix, rootfinder, short_circuit, signature
from .solve import _validated, solve_functions

WARM_STEP_OUTPUTS = ("z", "tip_position", "tip_rotation", "jacobian", "residual_norm", "chord_steps", "stage",
                     "converged", "status", "invalid_input_bits")


def warm_step_function(model: ShapeModel, settings: CodegenSettings | None = None) -> ca.Function:
    """``<model>_warm_step(q, w, [p,] z0, J0) -> (z, tip_position, tip_rotation, jacobian,
    residual_norm, chord_steps, stage, converged)``: a controller step that carries the shooting
    Jacobian (d residual / d z, n_z x n_z) from one call to the next (cached on the model).

    Four stages, each run only if the one before missed the tolerance (short-circuiting
    ``Function.conditional``):

    0. chord Newton with the given J0: z_{k+1} = z_k - J0^-1 r(z_k), up to
       ``settings.warm_chord_iterations`` steps, stopping at the first z_k with
       max|r(z_k)| <= tolerance (one LU/QR of J0, then one residual evaluation per step). The
       first step is the implicit-function predictor z0 - J0^-1 dr/dq dq to first order, without
       forming dr/dq. ``jacobian`` returns J0 unchanged.
    1. the exact Jacobian at z0, then the same chord steps from z0 with it; ``jacobian``
       returns that fresh Jacobian.
    2. the full generated solve from the guess (fast_newton from z0 and, if that fails, the load
       continuation: ``<name>_solve_tip`` with cold_start = 0), then the exact Jacobian at its
       result.
    3. if stage 2 did not converge: the cold solve, ``<name>_solve_tip`` with cold_start = 1
       (under a large load the ramp from the unloaded robot, ``policy.solve``), then the exact
       Jacobian at its result. A guess on a branch that ended (the robot snapped: a walk that
       twists the tubes against each other) or a carried failed z (NaN, garbage) sends the full
       solve from z0 astray; the cold solve finds the root a fresh start would. A converged
       stage-3 step may lie on another branch than the previous call's root: a jump of the tip,
       for the controller to treat as such.

    With ``settings.warm_step_full_solve`` False there are no stages 2 and 3: a miss of stage 1
    returns its last chord iterate with status ITERATION_LIMIT (NON_FINITE if not finite), and
    the step costs at most ``warm_step_bound(settings)`` evaluations.

    ``converged`` is 1 iff the returned z has max|residual| <= tolerance, everything is finite (the
    residual is evaluated at the returned z in every stage) and the branch test passes (stages 0
    and 1: the returned ``jacobian``'s det sign is not opposite to ``model.reference_det_sign``;
    stages 2 and 3: the solve's own test); ``status`` says why not (``numerics.status``; when
    stage 3 ran, its own status); ``stage`` says which stage returned (0-3); ``chord_steps``
    counts the chord steps of the stage that returned (-1 for stages 2 and 3). Any J0 is safe: a
    singular or wrong J0 (e.g. zeros on the first call) only sends the step to stage 1 or 2. The
    result agrees with ``model.solve`` to the tolerance (a different iteration reaches the same
    root), not to rounding, unless stage 2 or 3 ran (the same iterates as ``<name>_solve_tip``
    from z0 or from zeros).
    """
    settings = settings or CodegenSettings()
    # Keyed by the whole (frozen) settings: any field may change the graph.
    cache = model.__dict__.setdefault("_codegen_warm_step_functions", {})
    if settings not in cache:
        cache[settings] = _build_warm_step(model, settings)
    return cache[settings]


def warm_step_bound(settings: CodegenSettings) -> tuple[int, int] | None:
    """(residual evaluations, Jacobian evaluations) that one ``<name>_warm_step`` call costs at
    most, or None when the full-solve fallback is on (``warm_step_full_solve``: stages 2 and 3,
    fast_newton and the load ramp, have budgets of their own, far above a controller tick's;
    without it neither runs). Each chord stage
    evaluates the residual at its C + 1 iterates (C = ``warm_chord_iterations``); stage 1 adds
    the one fresh Jacobian."""
    if settings.warm_step_full_solve:
        return None
    return 2 * (settings.warm_chord_iterations + 1), 1


def warm_step_evaluations(stage: int, chord_steps: int, settings: CodegenSettings) -> tuple[int, int] | None:
    """(residual evaluations, Jacobian evaluations) of a warm step that returned from ``stage``
    after ``chord_steps`` chord steps (its outputs), or None for stages 2 and 3 (the full and
    the cold solve count their own iterations)."""
    if stage >= 2:
        return None
    first = settings.warm_chord_iterations + 1 if stage == 1 else 0
    return first + chord_steps + 1, stage


def _stage_symbols(model: ShapeModel) -> list:
    """Inputs of every stage and chain level: (z, q, w, p, z0, H ~ J^-1, J, previous step dz,
    previous residual r)."""
    graph, n_z = model.graph, model.n_unknowns
    return [ca.MX.sym("z", n_z), ca.MX.sym("q", graph.sparsity_in(1)), ca.MX.sym("w", graph.sparsity_in(2)),
            ca.MX.sym("p", graph.sparsity_in(3)), ca.MX.sym("z0", n_z), ca.MX.sym("H", n_z, n_z),
            ca.MX.sym("J", n_z, n_z), ca.MX.sym("dz", n_z), ca.MX.sym("r", graph.sparsity_out(0))]


def _dense_inverse(model: ShapeModel) -> ca.Function:
    """The small dense inverse of the model's shooting Jacobian (``det_sign.dense_inverse``)."""
    return dense_inverse(model.name, model.n_unknowns)


def _chord_chain(model: ShapeModel, settings: CodegenSettings, invert: ca.Function, stage: int,
                 tail: ca.Function | None) -> ca.Function:
    """Level functions (z, q, w, p, z0, H, J, dz, r) -> outputs, innermost first. Level k
    evaluates r(z_k) and returns z_k if converged; else (k > 0, ``warm_broyden``) it updates
    H ~ J^-1 by the "good" Broyden rank-one (Sherman-Morrison) update with the previous step
    (dz, r) and steps on, z_{k+1} = z_k - H r(z_k); the last level calls ``tail`` instead (None:
    returns its own iterate, converged or not: the bounded step's end). What
    only a returning level needs (the carried matrix inv(H), its det sign, the status) is
    computed in its short-circuit branch, not at every level."""
    chord_steps = settings.warm_chord_iterations
    following = tail
    for level in reversed(range(chord_steps + 1)):
        inputs = _stage_symbols(model)
        z, q, w, p, z0, H, J, dz, r_prev = inputs
        outputs, norm, ok = evaluate_graph(model.graph, settings.tolerance, z, q, w, p)
        residual = outputs["residual"]
        updated = level > 0 and settings.warm_broyden
        if updated:
            Hy = H @ (residual - r_prev)
            H = H + ((dz - Hy) @ (dz.T @ H)) / (dz.T @ Hy)
        label = f"{model.name}_warm_s{stage}_l{level}"
        returned = [z, outputs["tip_position"], outputs["tip_rotation"], norm, ok, H, J]
        kept = [ca.MX.sym(f"kept_{k}", v.sparsity()) for k, v in enumerate(returned)]
        z_k, tip_k, rotation_k, norm_k, ok_k, H_k, J_k = kept
        # The matrix to carry on: J itself unless a secant update changed H.
        carried = invert(H_k) if updated else J_k
        # the branch test on the carried matrix (J0, a fresh J or its secant update): a sign
        # opposite to the reference's flags the root; a singular one (e.g. J0 = 0 with z0 already
        # a root) says nothing and is not flagged
        status = status_expression(0, norm_k < ca.inf, ok_k, det_sign(carried) != -model.reference_det_sign)
        done = [z_k, tip_k, rotation_k, carried, norm_k, ca.MX(level), ca.MX(stage),
                status == int(SolveStatus.CONVERGED), status]
        more = _stage_symbols(model)
        keep = ca.Function(label + "_keep", [*more, *kept], done)
        step = -H @ residual
        z_next = z + step if level < chord_steps else z
        if following is None:
            # the bounded step's last level: this iterate, with its honest status (ITERATION_LIMIT
            # or NON_FINITE when it missed), whatever it is
            following = ca.Function(label + "_eval", inputs, keep(z_next, q, w, p, z0, H, J, step, residual,
                                                                  *returned))
            continue
        on = ca.Function(label + "_on", [*more, *kept], following(*more))
        switch = ca.Function.conditional(label, [on], keep)
        following = ca.Function(label + "_eval", inputs,
                                switch(ok, z_next, q, w, p, z0, H, J, step, residual, *returned))
    return following


def _full_solve_stage(model: ShapeModel, settings: CodegenSettings, jacobian_and_residual) -> ca.Function:
    """Stages 2 and 3: the full solve from the guess z0 (``<name>_solve_tip`` with cold_start 0);
    if it did not converge, the cold solve (cold_start 1, short-circuit); then the exact Jacobian
    at the result of the stage that returned."""
    newton_tip = solve_functions(model, replace(settings, specialize=False, chord_iterations=0))["solve_tip"]
    inputs = _stage_symbols(model)
    z, q, w, p, z0, H, J, dz, r = inputs
    # (z, tip_position, tip_rotation, residual_norm, converged, status) and the stage
    from_guess = list(newton_tip(q, w, p, z0, 0))[:6] + [ca.MX(2)]
    cold = list(newton_tip(q, w, p, ca.DM.zeros(model.n_unknowns), 1))[:6] + [ca.MX(3)]
    keep = from_guess[4] if model.n_unknowns else ca.MX(1)
    names = (model.name + "_warm_cold_switch", model.name + "_warm_cold", model.name + "_warm_solved")
    switch = short_circuit(names, inputs, cold, from_guess, "solved")
    z_n, tip_n, rotation_n, norm_n, ok_n, status_n, stage_n = switch(keep, *inputs, *from_guess)
    jacobian_n = ca.densify(jacobian_and_residual(z_n, q, w, p)[0])
    return ca.Function(model.name + "_warm_newton", inputs,
                       [z_n, tip_n, rotation_n, jacobian_n, norm_n, ca.MX(-1), stage_n, ok_n, status_n])


def _refresh_stage(model: ShapeModel, chain: ca.Function, jacobian_and_residual, invert: ca.Function) -> ca.Function:
    """Stage 1: a fresh Jacobian at z0 (the previous root, near; the last chord iterate may be far
    off when J0 was bad), then ``chain`` (the chord steps) from z0 with it."""
    inputs = _stage_symbols(model)
    z, q, w, p, z0, H, J, dz, r = inputs
    jacobian_1 = ca.densify(jacobian_and_residual(z0, q, w, p)[0])
    return ca.Function(model.name + "_warm_refresh", inputs,
                       chain(z0, q, w, p, z0, invert(jacobian_1), jacobian_1, dz, r))


def _build_warm_step(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """Stage 0 (the caller's J0) -> stage 1 -> stages 2 and 3, as one Function of (q, w, [p,] z0, J0)."""
    n_z = model.n_unknowns
    # The rootfinder's own Jacobian Function (jacobian, residual): the same C as the solve's.
    jacobian_and_residual = rootfinder(model, settings).get_function("jac_g_x")
    invert = _dense_inverse(model)
    newton_stage = _full_solve_stage(model, settings, jacobian_and_residual) if settings.warm_step_full_solve else None
    refresh_stage = _refresh_stage(model, _chord_chain(model, settings, invert, 1, newton_stage),
                                   jacobian_and_residual, invert)
    first_chain = _chord_chain(model, settings, invert, 0, refresh_stage)
    q, w, p_sym, z0 = _stage_symbols(model)[1:5]
    J0 = ca.MX.sym("J0", n_z, n_z)
    p = design_input(model, settings, p_sym)
    n_r = model.graph.sparsity_out(0).nnz()
    names = list(WARM_STEP_OUTPUTS[:-1])
    label = f"warm{settings.warm_chord_iterations}" + ("" if settings.warm_step_full_solve else "_bounded")
    step = ca.Function(f"{model.name}_{label}_chain", [z0, q, w, p_sym, J0],
                       list(first_chain(z0, q, w, p, z0, invert(J0), J0, ca.DM.zeros(n_z), ca.DM.zeros(n_r))))
    out, bits = _validated(model, settings, list(step(z0, q, w, p_sym, J0)), names, z0, q, w, p, p_sym, J0,
                           label=label)
    inputs, in_names = signature(settings, q, w, p_sym, z0=z0, J0=J0)
    return ca.Function(function_prefix(model, settings) + "_warm_step", inputs, out + [bits], in_names,
                       list(WARM_STEP_OUTPUTS))
