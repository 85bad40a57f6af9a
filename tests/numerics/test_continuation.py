"""The continuation's step control on a scalar path with a known branch: a corrector that jumps
to another root with the same det sign is caught by the corrector-distance rule alone."""

import numpy as np
import pytest

from ctr_casadi.numerics.continuation import ContinuationRules, corrector_is_close, follow

RULES = ContinuationRules(initial_steps=4, corrector_max_iter=6, max_solves=64, min_step=1e-3)
#: The other branch: the same det sign (+1), 5 away from the followed one z(t) = t.
OTHER_BRANCH = 5.0


def jumping_corrector(reach: float):
    """corrector(z_guess, q, w) at t = w[0]: the followed root t if the guess is within ``reach``
    of it, else the other branch's root t + 5 (converged either way, one iteration)."""

    def correct(z, q, w):
        t = float(w[0])
        root = t if abs(float(z[0]) - t) <= reach else t + OTHER_BRANCH
        return np.array([root]), True, 0.0, 1

    return correct


def slanted_path_point(slope: float):
    """path_point: det sign +1 everywhere and a tangent of ``slope`` (the true one is 1)."""
    return lambda z, q, w: (1, np.array([slope]))


def test_a_jump_with_the_same_det_sign_is_rejected_and_the_step_halved():
    # tangent 0.8 against the true 1: the prediction misses the branch by 0.2 h, the corrector
    # jumps once that exceeds 0.02 (h > 0.1), which the first step 1/4 does
    result = follow(jumping_corrector(0.02), slanted_path_point(0.8), np.array([0.0]),
                    (np.zeros(1), np.zeros(1)), (np.zeros(1), np.ones(1)), RULES)
    assert result.completed
    assert result.unknowns == pytest.approx([1.0], abs=1e-12)


def test_without_the_distance_rule_the_jump_would_pass():
    # the same path with the rule made toothless: the sign test alone lands on the other branch
    # (what the continuation did before the rule)
    loose = ContinuationRules(4, 6, 64, 1e-3, max_corrector_ratio=1e9)
    result = follow(jumping_corrector(0.02), slanted_path_point(0.8), np.array([0.0]),
                    (np.zeros(1), np.zeros(1)), (np.zeros(1), np.ones(1)), loose)
    assert result.completed
    assert result.unknowns == pytest.approx([1.0 + OTHER_BRANCH], abs=1e-12)


def test_distance_rule_in_max_norms_with_its_floor():
    last, pred = np.array([1.0, -2.0]), np.array([1.1, -2.0])  # predictor step 0.1
    assert corrector_is_close(np.array([1.14, -2.0]), pred, last, 0.5)  # 0.04 <= 0.5 (0.1 + 3e-6)
    assert not corrector_is_close(np.array([1.16, -2.0]), pred, last, 0.5)
    # no predictor step (a zero tangent): only the floor 1e-6 (1 + max|z_last|) = 3e-6
    assert corrector_is_close(last + 1e-6, last, last, 0.5)
    assert not corrector_is_close(last + 2e-6, last, last, 0.5)
