"""Actuations in the wrong unit (``description/robot.py``): an |alpha| over four turns warns "alpha
is in rad", a beta over 2 m warns "beta is in m"; both stay valid. Every beta error whose numbers
suggest mm says that beta is in metres."""

import math
import warnings

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.description.robot import PLAUSIBLE_ROTATION, ImplausibleValueWarning, validate_actuations


def test_degrees_and_millimetres_warn_once_per_field_and_stay_valid():
    with pytest.warns(ImplausibleValueWarning) as caught:
        actuation = cc.Actuation((0.0, 90.0, -180.0), (3.0, 2.5, 0.06))
    messages = [str(w.message) for w in caught]
    assert messages == [
        "alpha is in rad: alpha[2] = -180 (over four turns, 25.13 rad) looks like degrees (-3.14159 rad)",
        "beta is in m: beta[0] = 3 m (over 2 m) looks like mm (0.003 m)",
    ]
    assert caught[0].filename == __file__  # the warning points at the caller's line
    assert actuation.alpha == (0.0, 90.0, -180.0)  # not converted


def test_plausible_values_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cc.Actuation((PLAUSIBLE_ROTATION, -PLAUSIBLE_ROTATION), (2.0, 0.0))


@pytest.mark.parametrize(
    "beta, rule",
    [
        ((-60.0, -70.0, -120.0), "beta must be >= 0"),
        ((60.0, 70.0, 120.0), "beta must be non-increasing"),
        ((120.0, 70.0, 60.0), "must lie beyond the base plate"),
    ],
)
def test_beta_errors_in_mm_say_beta_is_in_metres(table2, beta, rule):
    with pytest.warns(ImplausibleValueWarning):
        actuation = cc.Actuation((0.0, 0.0, 0.0), beta)
    with pytest.raises(ValueError) as caught:
        actuation.validate_for(table2)
    largest = max(beta, key=abs)
    assert rule in str(caught.value) and str(caught.value).endswith(f"(beta is in m: {largest:g} looks like mm)")


def test_beta_errors_in_metres_have_no_unit_hint(table2):
    with pytest.raises(ValueError) as caught:
        cc.Actuation((0.0, 0.0, 0.0), (0.06, 0.07, 0.12)).validate_for(table2)
    assert "beta is in m" not in str(caught.value)


def test_a_batch_row_in_mm_names_the_row_and_the_unit(table2):
    Q = np.array([[0, 0, 0, 0.12, 0.07, 0.06], [0, 0, 0, 120, 70, 60]])
    with pytest.raises(ValueError, match=r"actuations\[1\]: .*\(beta is in m: 120 looks like mm\)"):
        validate_actuations(Q, table2)
    assert math.isclose(PLAUSIBLE_ROTATION, 8 * math.pi)
