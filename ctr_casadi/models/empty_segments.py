"""Zero-length segments (unused point-force slots, curvature starts inside the actuation unit)
skipped in the graph at the cost of about one right-hand side, with the derivatives of the steps
they skip."""

from __future__ import annotations

import casadi as ca


def rate_at_zero_length(step: ca.Function) -> ca.Function:
    """d step / dh at h = 0 of a node step ``step(y, ..., h, ...) -> (y_next, ...)`` (its input
    named "h"), as an SX Function of the other inputs: the ODE right-hand side at y, for every
    consistent scheme. Substituting h = 0 folds the derivative down to about one right-hand side."""
    inputs = [ca.SX.sym(step.name_in(k), step.sparsity_in(k)) for k in range(step.n_in())]
    at = step.index_in("h")
    rate = ca.substitute(ca.jacobian(step.call(inputs)[0], inputs[at]), inputs[at], ca.SX(0))
    kept = [k for k in range(step.n_in()) if k != at]
    return ca.Function(step.name() + "_rate", [inputs[k] for k in kept], [rate], [step.name_in(k) for k in kept],
                       ["rate"], {"cse": True})


def skipping_empty_segments(section: ca.Function, step: ca.Function) -> ca.Function:
    """``section(y, *args) -> (states, *others)`` (``step`` mapped over the nodes of one segment,
    a mapaccum) as a short-circuiting switch ``(empty, y, *args)``: if ``empty`` is nonzero the
    section is not evaluated, and node k of the segment is y + (h_1 + ... + h_k) F, with F =
    ``rate_at_zero_length(step)`` at y (the other outputs are zeros).

    Unused point-force slots (a zero force at s = 0) and curvature starts inside the actuation
    unit give segments of length exactly 0: there every h_k is 0, so the nodes equal y exactly, as
    the skipped steps would give, and the first-order term makes the derivatives those of the
    skipped steps too: the identity in y (Newton's Jacobian), F in the node lengths (a slot
    moved off s = 0, coinciding tube tips pulled apart), zero in the rest. Evaluating F costs
    about one ODE right-hand side instead of the segment's steps. (The PCS paper formulation's
    pieces recompute the moment from the fed-back corners rather than carry it: there skipped
    nodes carry the incoming moment, which equals the recomputed one at a solution; no residual
    reads it.) CasADi generates ``if/else`` C for the switch, evaluates one branch in its virtual
    machine, and differentiates the switch as a switch of the branches' derivatives
    (``Function.if_else``)."""
    args = [ca.MX.sym(section.name_in(k), section.sparsity_in(k)) for k in range(section.n_in())]
    at = step.index_in("h")
    rate = rate_at_zero_length(step)(*[args[0]] + [v[:, 0] for k, v in enumerate(args[1:], 1) if k != at])
    outputs = [ca.repmat(args[0], 1, section.size2_out(0)) + rate @ ca.cumsum(args[at], 1)]
    outputs += [ca.MX.zeros(section.size1_out(k), section.size2_out(k)) for k in range(1, section.n_out())]
    empty = ca.Function(section.name() + "_empty", args, outputs, section.name_in(), section.name_out())
    return ca.Function.if_else(section.name() + "_or_empty", empty, section)
