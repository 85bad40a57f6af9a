"""CalibrationResult: predictions in the measurement frame, its statistics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from . import synthetic


def test_predict_at_the_truth_reproduces_the_measured_tips():
    _, result = synthetic.noisy_fit()
    at_truth = dataclasses.replace(result, theta=synthetic.truth_theta())
    Q = synthetic.actuations(8, seed=5)  # rows the fit never saw
    exact = synthetic.measured(Q, noise=0.0, seed=5).tip_positions  # model.solve at the truth robot
    assert np.abs(at_truth.predict(Q) - exact).max() < 1e-9  # two solves of one root [m]


def test_predict_checks_its_input_and_statistics_are_in_mm():
    _, result = synthetic.noisy_fit()
    with pytest.raises(ValueError, match=r"actuations must be a finite \(K, 4\) array"):
        result.predict(np.zeros((3, 6)))
    stats = result.error_statistics()
    errors_mm = result.tip_errors * 1e3
    assert stats["max"] == pytest.approx(errors_mm.max()) and stats["median"] == pytest.approx(np.median(errors_mm))
    assert result.summary()["tip_error_mm"] == stats
