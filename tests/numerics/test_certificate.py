"""The conjugate-point certificate on closed-form Jacobi fields: the Euler column (a straight
clamped-free rod under a compressive dead tip load P, k^2 = P / EI), whose Jacobi fields from the
clamp are u = sin(k s) / k, p = EI cos(k s); stable iff k L < pi / 2 (P < pi^2 EI / (4 L^2))."""

import math

import numpy as np
import pytest

from ctr_casadi.numerics.certificate import certify, normalized_det
from ctr_casadi.numerics.stability import det_sign
from tests.references import certify_node_by_node


def euler_column_fields(kL, planes=1, nodes=400, length=1.0):
    """(s, U, P) of a column bending in ``planes`` identical planes (2: the 3D rod, a double
    conjugate point), momentum scaled by EI / L (EI = 1)."""
    s = np.linspace(0.0, length, nodes + 1)
    k = kL / length
    U = np.zeros((s.size, planes, planes))
    P = np.zeros_like(U)
    for j in range(planes):
        U[:, j, j] = np.sin(k * s) / k
        P[:, j, j] = np.cos(k * s) * length
    return s, U, P


@pytest.mark.parametrize("planes", [1, 2])
@pytest.mark.parametrize("load_ratio", [0.5, 0.9, 1.1, 4.0, 8.0, 9.3, 20.0])
def test_euler_column_certified_iff_below_the_euler_load(planes, load_ratio):
    """load_ratio = P / (pi^2 EI / 4 L^2). Just above 9 (k L just above 3 pi / 2) the tip's
    det-sign test says stable (two negative directions: its sign is +1 again), the certificate not."""
    kL = 0.5 * math.pi * math.sqrt(load_ratio)
    s, U, P = euler_column_fields(kL, planes)
    result = certify(s, U, P, [s[-1]] * planes)
    assert result.certified is (load_ratio < 1)
    assert (result.margin > 0) is (load_ratio < 1)
    if 9 < load_ratio < 25 and planes == 1:
        assert det_sign(P[-1]) == 1  # the det-sign test is fooled ...
        assert "conjugate point" in result.failure  # ... the conjugate point is not
        assert result.failure_arc_length == pytest.approx(math.pi / kL, abs=2 * s[1])
    if not result.certified:
        assert "mm" in result.failure


def test_the_margin_is_the_tip_form_and_goes_to_zero_at_the_euler_load():
    """One plane: the only free-end check is the swap at the tip, whose normalized determinant is
    cos(kL) / sqrt(sin^2(kL) / (kL)^2 + cos^2(kL)) (U = sin(kL)/k, P = cos(kL) with L = 1)."""
    margins = []
    for kL in np.linspace(0.1, 0.499 * math.pi, 5):
        s, U, P = euler_column_fields(kL)
        margins.append(certify(s, U, P, [1.0]).margin)
        assert margins[-1] == pytest.approx(math.cos(kL) / math.hypot(math.sin(kL) / kL, math.cos(kL)), rel=1e-12)
    assert all(np.diff(margins) < 0) and margins[-1] < 0.01


def test_normalized_det_is_field_independent():
    rng = np.random.default_rng(0)
    U, P = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    Z = rng.normal(size=(3, 3))
    Z *= np.sign(np.linalg.det(Z))
    assert normalized_det(U @ Z, P @ Z) == pytest.approx(normalized_det(U, P), rel=1e-12)
    assert normalized_det(np.diag([1.0, 0.0, 1.0]), np.eye(3)) == 0.0


def test_bad_shapes_are_a_value_error():
    with pytest.raises(ValueError, match="config and momentum"):
        certify([0.0, 1.0], np.zeros((2, 2, 2)), np.zeros((2, 2, 3)), [1.0, 1.0])


def assert_same_as_node_by_node(*fields, **options):
    """The batched ``certify`` and the per-frame walk it replaced (tests/references.py) agree:
    the same verdict, arc length and message, the margin to round-off."""
    new, old = certify(*fields, **options), certify_node_by_node(*fields, **options)
    assert new.certified is old.certified
    np.testing.assert_equal(new.failure_arc_length, old.failure_arc_length)  # nan == nan here
    assert new.failure.split(" (normalized det")[0] == old.failure.split(" (normalized det")[0]
    assert new.margin == pytest.approx(old.margin, rel=1e-12, abs=1e-15, nan_ok=True)
    assert new.conclusive is old.conclusive
    return new


def rotated_planes_fields(frequencies, rotation_seed, nodes=60):
    """m independent Euler columns (u = sin(w s)/w, p = cos(w s)) seen through an orthogonal
    change of coordinates: a Lagrangian frame with coupled rows."""
    s = np.linspace(0.0, 1.0, nodes + 1)
    Q = np.linalg.qr(np.random.default_rng(rotation_seed).normal(size=(len(frequencies),) * 2))[0]
    Q[:, 0] *= np.sign(np.linalg.det(Q))  # det U > 0 just after the clamp
    U = np.einsum("ij,kj->kij", Q, np.sin(np.outer(s, frequencies)) / np.asarray(frequencies))
    P = np.einsum("ij,kj->kij", Q, np.cos(np.outer(s, frequencies)))
    return s, U, P


@pytest.mark.parametrize("planes", [1, 2])
@pytest.mark.parametrize("load_ratio", [0.5, 1.1, 9.3, 20.0])
def test_batched_certify_equals_the_node_by_node_walk_on_euler_columns(planes, load_ratio):
    s, U, P = euler_column_fields(0.5 * math.pi * math.sqrt(load_ratio), planes, nodes=100)
    assert_same_as_node_by_node(s, U, P, [s[-1]] * planes)


@pytest.mark.parametrize("frequencies, ends, failure", [
    ((0.5, 1.0, 1.4), (1.0, 0.35, 0.7), ""),  # ends at three nodes, not in row order
    ((0.5, 3.5, 1.0), (1.0, 1.0, 0.2), "conjugate point at"),
    ((0.5, 1.0, 2.0), (0.5, 1.0, 1.0), "b's free end not definite"),
    ((0.5, 40.0, 1.0), (1.0, 1.0, 1.0), "too coarsely sampled"),
])
def test_batched_certify_equals_the_node_by_node_walk_on_coupled_frames(frequencies, ends, failure):
    s, U, P = rotated_planes_fields(frequencies, rotation_seed=len(frequencies) + int(10 * ends[2]))
    result = assert_same_as_node_by_node(s, U, P, ends, ["a", "b", "c"])
    assert result.certified is (not failure) and failure in result.failure
    # too coarse nodes neither certify nor refute: the det sign alone judges such a root
    assert result.conclusive is ("coarse" not in failure) and result.refuted is bool(failure and "coarse" not in failure)


def test_batched_certify_equals_the_node_by_node_walk_on_non_finite_fields():
    s, U, P = rotated_planes_fields((0.5, 1.0), rotation_seed=3)
    U[20, 0, 1] = np.nan
    result = assert_same_as_node_by_node(s, U, P, [1.0, 1.0])
    assert not result.certified and result.failure_arc_length == s[20]
