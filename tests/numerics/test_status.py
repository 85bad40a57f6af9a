"""The solve status codes (ABI), their reasons and the symbolic status rule."""

import itertools

import casadi as ca
import pytest

from ctr_casadi.numerics.status import SolveStatus, status_expression, status_from_values


def test_codes_are_the_abi_values():
    assert {s.name: int(s) for s in SolveStatus} == {
        "CONVERGED": 0, "ITERATION_LIMIT": 1, "NON_FINITE": 2, "UNSTABLE": 3, "BRANCH_CHANGED": 4,
        "INVALID_INPUT": 5, "SNAPPED": 6}


def test_every_status_has_a_one_line_reason():
    for status in SolveStatus:
        assert status.reason and "\n" not in status.reason
    assert SolveStatus.CONVERGED.converged and not SolveStatus.UNSTABLE.converged


@pytest.mark.parametrize("bits,finite,ok,sign,ramp", list(itertools.product((0, 4), (0, 1), (0, 1), (0, 1), (0, 1))))
def test_symbolic_rule_matches_python_rule(bits, finite, ok, sign, ramp):
    args = [ca.SX.sym(name) for name in "bfosr"]
    f = ca.Function("status", args, [status_expression(*args)])
    symbolic = int(f(bits, finite, ok, sign, ramp))
    python = status_from_values(residual_ok=bool(ok), finite=bool(finite), sign_ok=bool(sign),
                                ramp_failed=bool(ramp), invalid_bits=bits)
    assert symbolic == int(python)
