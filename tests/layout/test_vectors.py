"""The named layouts of p, w and the state matrix (``ctr_casadi.layout.vectors``). These tests
check the literal positions on purpose: they are the layouts' definition (module docstring), and
every other test reads entries through the names."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.layout.vectors import LoadVector


def test_load_vector_layout():
    loads = cc.Loads(
        tip_forces={1: (1, 2, 3)}, tip_moment=(4, 5, 6), point_forces=[(0.05, (7, 8, 9))],
        distributed_force=(10, 11, 12), gravity=(13, 14, 15),
    )
    w = LoadVector(3, 2).encode(loads)
    assert w.shape == (3 * 3 + 3 + 8 + 6,)
    np.testing.assert_array_equal(w[3:6], [1, 2, 3])
    np.testing.assert_array_equal(w[9:12], [4, 5, 6])
    np.testing.assert_array_equal(w[12:16], [0.05, 7, 8, 9])
    np.testing.assert_array_equal(w[16:20], 0)
    np.testing.assert_array_equal(w[20:], [10, 11, 12, 13, 14, 15])
    with pytest.raises(ValueError, match="point_force_slots"):
        LoadVector(3, 0).encode(loads)
