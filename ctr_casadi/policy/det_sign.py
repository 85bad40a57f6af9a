"""sign(det J) of a dense n x n Jacobian from a Householder QR factorization, for generated code:
O(n^3) operations instead of the factorial growth of the symbolic Laplace expansion ``ca.det``
(0.1 s to build at n = 7, 14 s at n = 9, the PCS paper formulation's n = 123 never finished).

With the reflection v = x + s_k |x| e_1, s_k = +1 if x_1 >= 0 else -1, each reflection has
det -1 and R_kk = -s_k |x|, so column k contributes det(H_k) sign(R_kk) = s_k and

    sign det J = prod_k  s_k [|x_k| > 0]

(a zero column gives 0, and so does a NaN: ``NaN > 0`` is false, so a NaN never matches a
reference sign). Up to ``UNROLLED_MAX`` unknowns the reflections are unrolled SX (branch-free
apart from the s_k choice, about 1.3 n^3 instructions); above it, ONE masked reflection step
written with MX matrix operations is folded (``Function.fold``): C code of constant size, a loop
of a few dense matrix products.
"""

from __future__ import annotations

import math
import threading

import casadi as ca
import numpy as np

#: Largest n whose reflections are unrolled (SX); larger matrices use the folded MX step.
UNROLLED_MAX = 16

_CACHE: dict = {}
_LOCK = threading.Lock()


def _unrolled(n: int, name: str) -> ca.Function:
    A = ca.SX.sym("J", n, n)
    J, sign = A, ca.SX(1)
    for k in range(n):
        x = A[k:, k]
        s = ca.if_else(x[0] >= 0, 1, -1)
        norm = ca.norm_2(x)
        sign = sign * s * (norm > 0)
        if k == n - 1:
            break
        v = ca.vertcat(x[0] + s * norm, x[1:])
        vtv = ca.dot(v, v)
        beta = ca.if_else(vtv > 0, 2 / vtv, 0)
        A = A[:, :]  # a copy: the block update below writes into it
        block = A[k:, k + 1:]
        A[k:, k + 1:] = block - (beta * v) @ (v.T @ block)
    return ca.Function(name, [J], [sign], ["J"], ["det_sign"], {"cse": True})


def _folded(n: int, name: str) -> ca.Function:
    """One masked reflection per step, folded twice (k1 x k2 >= n steps, the spare ones inactive):
    a single fold of n steps takes seconds to build at n ~ 100, two short nested ones do not."""
    X, c = ca.MX.sym("X", n * n + 1), ca.MX.sym("c", 2 * n + 1)
    A, sign = ca.reshape(X[:n * n], n, n), X[n * n]
    e, rows, active = c[:n], c[n:2 * n], c[2 * n]  # one-hot column k; 1 for rows >= k; step used
    x = (A @ e) * rows
    s = ca.if_else(ca.dot(e, x) >= 0, 1, -1)
    norm = ca.norm_2(x)
    v = x + s * norm * e
    vtv = ca.dot(v, v)
    beta = active * ca.if_else(vtv > 0, 2 / vtv, 0)
    step = ca.Function(name + "_step", [X, c], [ca.vertcat(ca.vec(A - (beta * v) @ (v.T @ A)),
                                                           ca.if_else(active, sign * s * (norm > 0), sign))])
    k1 = math.ceil(math.sqrt(n))
    k2 = math.ceil(n / k1)
    inner = step.fold(k1)
    block = ca.MX.sym("block", (2 * n + 1) * k1)
    outer = ca.Function(name + "_block", [X, block], [inner(X, ca.reshape(block, 2 * n + 1, k1))]).fold(k2)
    columns = np.zeros((2 * n + 1, k1 * k2))
    columns[:n, :n] = np.eye(n)
    columns[n:2 * n, :n] = np.tril(np.ones((n, n)))
    columns[2 * n, :n] = 1.0
    J = ca.MX.sym("J", n, n)
    final = outer(ca.vertcat(ca.vec(J), 1), ca.reshape(ca.DM(columns), (2 * n + 1) * k1, k2))
    return ca.Function(name, [J], [final[n * n]], ["J"], ["det_sign"])


def det_sign_function(n: int) -> ca.Function:
    """``det_sign(J) -> s`` for a dense n x n J, s in {-1, 0, +1} (cached per n)."""
    n = int(n)
    with _LOCK:
        if n not in _CACHE:
            name = f"det_sign_{n}"
            _CACHE[n] = _unrolled(n, name) if n <= UNROLLED_MAX else _folded(n, name)
        return _CACHE[n]


def _reflect_columns(n: int) -> np.ndarray:
    """The per-step inputs of the folded reflections: one-hot column k, rows >= k, active."""
    columns = np.zeros((2 * n + 1, n))
    columns[:n, :n] = np.eye(n)
    columns[n:2 * n, :n] = np.tril(np.ones((n, n)))
    columns[2 * n, :n] = 1.0
    return columns


def _nested_fold(step: ca.Function, n: int, width: int, name: str) -> ca.Function:
    """``step(X, c)`` folded over the n columns of a (width x n) input, as two nested folds of
    k1 x k2 >= n steps (the spare columns are zeros: ``step`` must leave X unchanged for them)."""
    k1 = math.ceil(math.sqrt(n))
    k2 = math.ceil(n / k1)
    inner = step.fold(k1)
    X = ca.MX.sym("X", step.sparsity_in(0))
    block = ca.MX.sym("block", width * k1)
    outer = ca.Function(name + "_block", [X, block], [inner(X, ca.reshape(block, width, k1))]).fold(k2)
    C = ca.MX.sym("C", width, n)
    padded = ca.horzcat(C, ca.MX.zeros(width, k1 * k2 - n)) if k1 * k2 > n else C
    return ca.Function(name, [X, C], [outer(X, ca.reshape(padded, width * k1, k2))])


def dense_inverse_function(n: int) -> ca.Function:
    """``inverse(J) -> J^-1`` for a large dense n x n J, as folded MX steps (C of constant size):
    the Householder reflections applied to [J | I] give [R | Q^T], then back substitution, one row
    per step. Never fails: a singular J gives inf/NaN (an MX linear solver would make the whole
    evaluation fail in CasADi's virtual machine instead)."""
    n = int(n)
    key = ("inverse", n)
    with _LOCK:
        if key in _CACHE:
            return _CACHE[key]
    name = f"dense_inverse_{n}"
    X, c = ca.MX.sym("X", 2 * n * n), ca.MX.sym("c", 2 * n + 1)
    A, B = ca.reshape(X[:n * n], n, n), ca.reshape(X[n * n:], n, n)
    e, rows, active = c[:n], c[n:2 * n], c[2 * n]
    x = (A @ e) * rows
    s = ca.if_else(ca.dot(e, x) >= 0, 1, -1)
    v = x + s * ca.norm_2(x) * e
    vtv = ca.dot(v, v)
    beta = active * ca.if_else(vtv > 0, 2 / vtv, 0)
    reflect = ca.Function(name + "_reflect", [X, c], [ca.vertcat(ca.vec(A - (beta * v) @ (v.T @ A)),
                                                                 ca.vec(B - (beta * v) @ (v.T @ B)))])
    # back substitution, row k = n-1 .. 0 (one-hot e): X_k = (Qt_k - R_k X) / R_kk
    Y, d = ca.MX.sym("Y", 3 * n * n), ca.MX.sym("d", n + 1)
    R, Qt, Xs = (ca.reshape(Y[i * n * n:(i + 1) * n * n], n, n) for i in range(3))
    e, active = d[:n], d[n]
    row = (e.T @ Qt - (e.T @ R) @ Xs) / ca.dot(e, R @ e)
    Xs_next = ca.if_else(active, Xs + e @ row, Xs)  # a select: the spare steps' 0/0 is not used
    solve = ca.Function(name + "_back", [Y, d], [ca.vertcat(ca.vec(R), ca.vec(Qt), ca.vec(Xs_next))])
    J = ca.MX.sym("J", n, n)
    factored = _nested_fold(reflect, n, 2 * n + 1, name + "_qr")(ca.vertcat(ca.vec(J), ca.vec(ca.DM.eye(n))),
                                                                   ca.DM(_reflect_columns(n)))
    backward = np.vstack([np.fliplr(np.eye(n)), np.ones((1, n))])
    result = _nested_fold(solve, n, n + 1, name + "_rows")(ca.vertcat(factored, ca.DM.zeros(n * n)), ca.DM(backward))
    f = ca.Function(name, [J], [ca.reshape(result[2 * n * n:], n, n)], ["J"], ["inverse"])
    with _LOCK:
        return _CACHE.setdefault(key, f)


def det_sign(J):
    """sign det J of an MX matrix expression (densified); +1 for an empty one."""
    n = J.shape[0]
    if n == 0:
        return ca.MX(1)
    return det_sign_function(n)(ca.densify(J))


def dense_inverse(name: str, n: int) -> ca.Function:
    """``<name>_dense_inverse(J) -> J^-1`` of a small dense n x n J as explicit SX (QR), or the
    folded ``dense_inverse_function`` above ``UNROLLED_MAX``: a singular J gives inf/NaN, which a
    finite check catches (an MX linear solver would make the whole evaluation fail in CasADi's
    virtual machine instead)."""
    if n > UNROLLED_MAX:  # SX QR is O(n^3) instructions: 148 MB of C at n = 123; fold it instead
        return dense_inverse_function(n)
    key = ("small inverse", name, int(n))
    with _LOCK:  # one Function per name: the warm step and the ramp share it (and its C)
        if key not in _CACHE:
            J = ca.SX.sym("J", n, n)
            _CACHE[key] = ca.Function(name + "_dense_inverse", [J], [ca.solve(J, ca.SX.eye(n))], {"cse": True})
        return _CACHE[key]
