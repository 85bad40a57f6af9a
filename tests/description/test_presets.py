"""The paper's presets: the Table 2 and Table 5 robots in SI units, and the Table 6 actuator paths
(start, end, sample counts, increments and stride)."""

import math

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.description.presets import TABLE6, table6_path


def test_presets_are_in_si_units(table2, table5):
    assert table2.n_tubes == 3
    inner = table2.tubes[0]
    assert inner.inner_diameter == pytest.approx(0.385e-3)
    assert inner.outer_diameter == pytest.approx(0.515e-3)
    assert inner.straight_length == pytest.approx(0.165)
    assert inner.curved_length == pytest.approx(0.100)
    assert inner.youngs_modulus == pytest.approx(70e9)
    assert inner.shear_modulus == pytest.approx(26.31e9)
    assert inner.second_moment == pytest.approx(math.pi * (0.515e-3**4 - 0.385e-3**4) / 64)
    assert inner.torsional_stiffness == pytest.approx(2 * 26.31e9 * inner.second_moment)
    assert table5.n_tubes == 2


# --- Table 6 paths -------------------------------------------------------------------------
def test_table6_paths_start_end_and_sample_counts(table5):
    # samples after the start = max over actuators of ceil(|end - start| / |increment|)
    expected_samples = {1: 360, 2: 360, 3: 113, 4: 338}
    for k, (d1e, d2e, _, _, a1e, a2e, _, _) in TABLE6.items():
        acts = cc.presets.table6_path(k)
        assert len(acts) == expected_samples[k] + 1
        np.testing.assert_array_equal(acts[0].q, [0.0, 0.0, 0.195, 0.115])
        np.testing.assert_allclose(acts[-1].q, [math.radians(a1e), math.radians(a2e), d1e / 1e3, d2e / 1e3],
                                   rtol=0, atol=1e-15)
        for a in acts:
            a.validate_for(table5)  # every sample is a valid actuation of the Table 5 robot


def test_table6_increments_follow_the_documented_signs():
    # path 3: dD = (0.6, -0.3) mm are insertion steps, so beta moves by (-0.6, +0.3) mm
    acts = cc.presets.table6_path(3)
    np.testing.assert_allclose(acts[1].q - acts[0].q,
                               [math.radians(0.8), math.radians(-0.8), -0.6e-3, 0.3e-3], rtol=1e-12, atol=1e-15)
    # path 1: beta_2 reaches its end 110 mm after 25 samples and then stays there
    acts = cc.presets.table6_path(1)
    assert acts[25].beta[1] == pytest.approx(0.110, abs=1e-15)
    assert acts[26].beta[1] == acts[25].beta[1]
    assert acts[26].alpha[0] > acts[25].alpha[0]


def test_table6_stride_keeps_start_and_end():
    full = table6_path(3)
    strided = table6_path(3, stride=6)
    assert len(strided) == 20
    np.testing.assert_array_equal(strided[0].q, full[0].q)
    np.testing.assert_array_equal(strided[-1].q, full[-1].q)
    np.testing.assert_array_equal(strided[1].q, full[6].q)


@pytest.mark.parametrize("k, stride", [(0, 1), (5, 1), (1.5, 1), (1, 0), (1, 2.5)])
def test_table6_bad_arguments(k, stride):
    with pytest.raises(ValueError):
        table6_path(k, stride=stride)
