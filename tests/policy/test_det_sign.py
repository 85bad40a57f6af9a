"""The det sign from a Householder factorization against LAPACK, unrolled and folded."""

import casadi as ca
import numpy as np
import pytest

from ctr_casadi.policy.det_sign import UNROLLED_MAX, dense_inverse_function, det_sign, det_sign_function


@pytest.mark.parametrize("n", [1, 2, 5, 9, UNROLLED_MAX, UNROLLED_MAX + 1, 40])
def test_sign_matches_lapack(n):
    rng = np.random.default_rng(n)
    f = det_sign_function(n)
    for _ in range(15):
        J = rng.normal(size=(n, n))
        assert int(float(f(J))) == int(np.sign(np.linalg.det(J)))
    assert float(f(np.full((n, n), np.nan))) == 0  # a NaN never equals a reference sign
    assert float(f(np.zeros((n, n)))) == 0


def test_symbolic_use_and_empty_matrix():
    J = ca.MX.sym("J", 3, 3)
    f = ca.Function("f", [J], [det_sign(J)])
    assert float(f(np.diag([1.0, -2.0, 3.0]))) == -1
    assert float(ca.Function("g", [], [det_sign(ca.MX(0, 0))])()["o0"]) == 1


@pytest.mark.parametrize("n", [3, UNROLLED_MAX + 1, 30])
def test_folded_inverse_inverts_and_never_fails(n):
    rng = np.random.default_rng(n)
    f = dense_inverse_function(n)
    J = rng.normal(size=(n, n))
    np.testing.assert_allclose(np.asarray(f(J)) @ J, np.eye(n), rtol=0, atol=1e-10)
    assert not np.isfinite(np.asarray(f(np.zeros((n, n))))).all()  # singular: inf/NaN, no exception
