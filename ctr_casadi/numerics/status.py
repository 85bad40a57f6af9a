"""The solve status: one integer code in Python (``Solution.status``) and in every generated
function (output ``status``, an integer-valued double), in place of a bare ``converged`` flag.

    code  name             meaning
    0     CONVERGED        residual <= tolerance, everything finite, det sign of dr/dz equals the
                           untwisted unloaded robot's (the stable reference)
    1     ITERATION_LIMIT  the residual is still above the tolerance after the allowed iterations
    2     NON_FINITE       the unknowns or the residual became NaN or infinite
    3     UNSTABLE         a root whose det(dr/dz) has the other sign than the reference: an unstable
                           equilibrium (or another branch); not the robot's shape
    4     BRANCH_CHANGED   the load ramp could not follow one branch to the full load (a stage kept
                           failing or flipped the det sign until the step or stage budget ran out)
    5     INVALID_INPUT    the inputs break a rule; which one is in ``invalid_input_bits``
    6     SNAPPED          (only with ``SolverSettings(after_fold="snap")``) the load path has a fold
                           at load fraction ``fold_load_fraction``: the root is the stable
                           equilibrium the robot lands on past it, followed to the full load

Priority when several apply: INVALID_INPUT (nothing is solved), then the final root test
(CONVERGED / SNAPPED / UNSTABLE need a root), then BRANCH_CHANGED, NON_FINITE, ITERATION_LIMIT.
``converged`` is ``status == CONVERGED``.

The numeric values are ABI: a controller compares against them (``<name>_controller.h`` has
``#define <NAME>_STATUS_CONVERGED 0`` ...), so never renumber; append new codes at the end.
"""

from __future__ import annotations

import enum

import casadi as ca


class SolveStatus(enum.IntEnum):
    """Why a solve ended; ``reason`` is one line for people."""

    CONVERGED = 0
    ITERATION_LIMIT = 1
    NON_FINITE = 2
    UNSTABLE = 3
    BRANCH_CHANGED = 4
    INVALID_INPUT = 5
    SNAPPED = 6

    @property
    def reason(self) -> str:
        return _REASONS[self]

    @property
    def converged(self) -> bool:
        return self is SolveStatus.CONVERGED


_REASONS = {
    SolveStatus.CONVERGED: "converged: residual <= tolerance, finite, and det(dr/dz) has the stable sign",
    SolveStatus.ITERATION_LIMIT: "not converged: the residual is above the tolerance after the allowed iterations",
    SolveStatus.NON_FINITE: "not converged: the unknowns or the residual became NaN or infinite",
    SolveStatus.UNSTABLE: "unstable: a root that fails the stability certificate (a conjugate point or an "
                          "indefinite free end) or whose det(dr/dz) sign differs from the untwisted unloaded robot's",
    SolveStatus.BRANCH_CHANGED: "branch changed: the load ramp could not follow one branch to the full load "
                                "(a fold, snap or fork on the load path)",
    SolveStatus.INVALID_INPUT: "invalid input: the inputs break a rule (see invalid_input_bits)",
    SolveStatus.SNAPPED: "snapped: the load path has a fold (fold_load_fraction); the root is the stable "
                         "equilibrium the robot lands on past it, followed to the full load",
}


def status_expression(valid_bits, finite, residual_ok, sign_ok, ramp_failed=0, snapped=0):
    """The status as a CasADi expression (MX or SX); every argument is 0/1 except ``valid_bits``
    (the validity bitmask, 0 = valid).

    finite: z and the residual are finite; residual_ok: max|r| <= tolerance; sign_ok: the det sign
    at the root equals the stable reference sign; ramp_failed: a load ramp ran and did not reach
    the full load on the start branch; snapped: it met a fold and reached the full load from the
    root it snapped to (a stable root is then SNAPPED, not CONVERGED).
    """
    S = SolveStatus
    root = ca.logic_and(ca.logic_and(finite, residual_ok), ca.logic_not(ramp_failed))
    solved = ca.if_else(sign_ok, ca.if_else(snapped, int(S.SNAPPED), int(S.CONVERGED)), int(S.UNSTABLE))
    unsolved = ca.if_else(ramp_failed, int(S.BRANCH_CHANGED),
                          ca.if_else(finite, int(S.ITERATION_LIMIT), int(S.NON_FINITE)))
    return ca.if_else(valid_bits != 0, int(S.INVALID_INPUT), ca.if_else(root, solved, unsolved))


def status_from_values(*, residual_ok: bool, finite: bool, sign_ok: bool = True, ramp_failed: bool = False,
                       invalid_bits: int = 0, snapped: bool = False) -> SolveStatus:
    """``status_expression`` for Python numbers (the same priority)."""
    S = SolveStatus
    if invalid_bits:
        return S.INVALID_INPUT
    if finite and residual_ok and not ramp_failed:
        return (S.SNAPPED if snapped else S.CONVERGED) if sign_ok else S.UNSTABLE
    if ramp_failed:
        return S.BRANCH_CHANGED
    return S.ITERATION_LIMIT if finite else S.NON_FINITE
