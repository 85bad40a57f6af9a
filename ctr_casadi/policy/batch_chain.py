"""The generated batch step: ``<name>_batch_chain``, the warm step chained over a block of
configurations in ONE call (what ``ctr_casadi.apps.batch.solve_batch`` runs in each thread).

A batch ordered so that each configuration is a neighbour of the one before (``apps.ordering``)
is solved best by the controller's warm step (``warm_step``) carried from one configuration to
the next: chord steps with the carried shooting Jacobian, a fresh Jacobian, the full solve, each
only if the cheaper one missed. ``Function.mapaccum`` runs that step over ``batch_block``
configurations inside the C, carrying (z, J) of the last CONVERGED configuration (a failed step
passes its own start on, so one failure does not start the next configuration from garbage);
the block's final carry comes out as ``z_last``/``J_last`` and goes into the next call.
Configurations under loads too large to trust a neighbour's start are skipped (left to cold
solves) by a limit on the load number, an input of the call.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca

from ..models.base import ShapeModel
from ..numerics.status import SolveStatus
from .settings import CodegenSettings
from .pieces import design_input, function_prefix, short_circuit, signature
from .warm_step import warm_step_function

#: Outputs of ``<name>_batch_chain``: the carry after the block, then one column per configuration.
BATCH_CHAIN_OUTPUTS = ("z_last", "J_last", "z", "tip_position", "tip_rotation", "residual_norm", "stage",
                       "chord_steps", "converged", "status", "invalid_input_bits")


def _chain_step(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """(z0, J0, q, w, [p,] max_load_number) -> (carried z, carried J, the warm step's outputs):
    the warm step from (z0, J0), carrying its result if it converged and (z0, J0) if not; skipped
    (stage -1, not converged, the carry unchanged) where the load number exceeds the limit."""
    warm = warm_step_function(model, replace(settings, warm_chord_iterations=settings.batch_chord_iterations))
    n_z, prefix = model.n_unknowns, function_prefix(model, settings)
    z0, J0 = ca.MX.sym("z0", n_z), ca.MX.sym("J0", n_z, n_z)
    q, w = ca.MX.sym("q", warm.sparsity_in(0)), ca.MX.sym("w", warm.sparsity_in(1))
    p = None if settings.specialize else ca.MX.sym("p", warm.sparsity_in(2))
    limit = ca.MX.sym("max_load_number")
    design = [] if p is None else [p]
    inputs = [z0, J0, q, w, *design, limit]
    out = dict(zip(warm.name_out(), warm(q, w, *design, z0, J0)))
    ok = out["converged"]
    chained = [ca.if_else(ok, out["z"], z0), ca.if_else(ok, out["jacobian"], J0),
               *(out[name] for name in BATCH_CHAIN_OUTPUTS[2:])]
    # skipped: not solved here (the caller solves the row cold), status ITERATION_LIMIT (no iteration)
    skipped = [z0, J0, z0, ca.DM.zeros(3), ca.DM.zeros(3, 3), ca.DM(ca.inf), ca.DM(-1), ca.DM(-1), ca.DM(0),
               ca.DM(int(SolveStatus.ITERATION_LIMIT)), ca.DM(0)]
    heavy = model.load_number_function(q, w, design_input(model, settings, p)) > limit
    names = (prefix + "_batch_skip_switch", prefix + "_batch_warm", prefix + "_batch_skip")
    switch = short_circuit(names, inputs, chained, skipped, "skipped")
    return ca.Function(prefix + "_batch_step", inputs, switch(heavy, *inputs, *skipped))


def batch_chain_function(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """``<model>_batch_chain(q, w, [p,] z0, J0, max_load_number) -> BATCH_CHAIN_OUTPUTS`` over
    B = ``batch_block`` configurations: q is 2n x B and w is n_w x B (one column per
    configuration), p one design for the block; z0 (n_z) and J0 (n_z x n_z) start the first
    configuration.

    Outputs per configuration k (column k, or columns 3k..3k+2 of ``tip_rotation``): what the
    warm step returns there (``warm_step_function`` with ``batch_chord_iterations`` chord steps
    per stage): z, tip pose, max-abs residual, stage (0-3), chord steps, converged. A
    configuration whose load number (``ShapeModel.load_number_function``) exceeds
    ``max_load_number`` is skipped: stage -1, not converged, the carry passed on unchanged (under
    large loads several equilibria exist, and a neighbour's start can reach another one than a
    cold solve's load continuation). A C-contiguous (B, m) numpy block is exactly such an m x B
    column-major input or output.
    """
    block, n_z = settings.batch_block, model.n_unknowns
    step = _chain_step(model, settings)
    chained = step.mapaccum(function_prefix(model, settings) + "_batch_accumulate", block, 2)
    Q, W = ca.MX.sym("q", step.sparsity_in(2).size1(), block), ca.MX.sym("w", step.sparsity_in(3).size1(), block)
    Z0, JJ0 = ca.MX.sym("z0", n_z), ca.MX.sym("J0", n_z, n_z)
    P = None if settings.specialize else ca.MX.sym("p", step.sparsity_in(4).size1())
    limit = ca.MX.sym("max_load_number")
    design = [] if P is None else [ca.repmat(P, 1, block)]
    result = chained(Z0, JJ0, Q, W, *design, ca.repmat(limit, 1, block))
    # mapaccum returns every carried value; the block's last one starts the next block.
    outputs = [result[0][:, -1], result[1][:, (block - 1) * n_z:], *result[2:]]
    inputs, names = signature(settings, Q, W, P, z0=Z0, J0=JJ0, max_load_number=limit)
    return ca.Function(function_prefix(model, settings) + "_batch_chain", inputs, outputs, names,
                       list(BATCH_CHAIN_OUTPUTS))
