"""A guess never buys an unstable root (``models.cold_resolve``), in the VM: issue 20's rod (OD
0.5 mm, 100 mm, E 70 GPa, 0.5 N along +x: F l^2 / EI = 23, Cosserat-40), whose direct Newton from
a zero guess lands on the looped root (UNSTABLE: a conjugate point, tests/models/test_certificate.py),
is solved again cold and comes back on the load path, certified; a guessed root the det sign
refutes is solved again too, and an answer the cold continuation already gave is not solved twice."""

import math

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen.backend import using
from ctr_casadi.models import cold_resolve

from ..conftest import LOAD_PATH_TIP_MM, LOOPED_TIP_MM

def test_a_zero_guess_onto_the_looped_root_is_solved_again_cold(looping_rod, looping_rod_problem):
    zeros = np.zeros(looping_rod.n_unknowns)
    with using("vm"):
        guessed = looping_rod._solve_in_vm(*looping_rod_problem, zeros, None)  # what the guess alone buys
        solution = looping_rod.solve(*looping_rod_problem, guess=zeros)
        cold = looping_rod.solve(*looping_rod_problem)
    np.testing.assert_allclose(guessed.tip_position[[0, 2]] * 1e3, LOOPED_TIP_MM, atol=0.01)
    assert guessed.status is cc.SolveStatus.UNSTABLE and guessed.strategy == "newton"
    assert guessed.residual_norm <= looping_rod.settings.tolerance and guessed.certificate_margin <= 0
    np.testing.assert_allclose(solution.tip_position[[0, 2]] * 1e3, LOAD_PATH_TIP_MM, atol=0.01)
    assert solution.status is cc.SolveStatus.CONVERGED and solution.stable is True
    assert solution.certificate_margin > 0
    assert solution.strategy == "cold-resolve+" + cold.strategy == "cold-resolve+load-continuation"
    np.testing.assert_array_equal(solution.unknowns, cold.unknowns)  # the cold path's own answer
    assert solution.iterations == guessed.iterations + cold.iterations


def fork_model():
    inner = cc.Tube(0.4e-3, 0.8e-3, 0.2, 0.1, 6.0, 70e9, 26e9)
    outer = cc.Tube(0.9e-3, 1.01e-3, 0.2, 0.1, 6.0, 70e9, 26e9)
    return cc.CosseratModel(cc.Robot((inner, outer)), steps_per_segment=10)


def test_a_det_sign_unstable_guess_is_solved_again_once():
    """The symmetric fork (alpha = (pi/2, -pi/2)): its symmetric root has the other det sign. As a
    guess of the unloaded problem (direct Newton keeps it) it is solved again cold, and the cold
    answer, UNSTABLE as well, is returned as it is; under a load the solver already went on by
    the continuation from the cold guess (numerics.newton), and that answer is not re-solved."""
    model = fork_model()
    actuation = cc.Actuation((math.pi / 2, -math.pi / 2), (0.2, 0.2))
    with using("vm"):
        for loads, strategy in ((None, "cold-resolve+newton"), (cc.Loads(tip_forces={0: (0.0, 0.02, 0.0)}),
                                                                "load-continuation")):
            cold = model.solve(actuation, loads)
            guessed = model.solve(actuation, loads, guess=cold.unknowns)
            assert cold.status is guessed.status is cc.SolveStatus.UNSTABLE
            assert guessed.strategy == strategy and guessed.stable is False
            np.testing.assert_array_equal(guessed.unknowns, cold.unknowns)


class _Fake:
    """A solve that records its guesses and answers with the given strategy and status."""

    def __init__(self, status, strategy):
        self.status, self.strategy, self.guesses = status, strategy, []

    def __call__(self, actuation, loads, guess, robot):
        self.guesses.append(guess)
        cold = guess is None
        return cc.Solution(model="fake", tip_position=np.zeros(3), tip_rotation=np.eye(3), backbone=np.zeros((1, 3)),
                           arc_length=np.zeros(1), frames=np.eye(3)[None], twist_angle=np.zeros((1, 1)),
                           torsion=np.zeros((1, 1)), converged=cold, residual_norm=0.0, iterations=3,
                           unknowns=np.zeros(1), strategy="load-continuation" if cold else self.strategy,
                           solve_time_s=0.5, status=cc.SolveStatus.CONVERGED if cold else self.status)


@pytest.mark.parametrize("status, strategy, resolved", [
    (cc.SolveStatus.UNSTABLE, "newton", True), (cc.SolveStatus.UNSTABLE, "load-continuation", False),
    (cc.SolveStatus.CONVERGED, "newton", False), (cc.SolveStatus.ITERATION_LIMIT, "failed", False)])
def test_only_a_root_the_guess_bought_is_solved_again(status, strategy, resolved):
    solve = _Fake(status, strategy)
    guess = np.ones(1)
    solution = cold_resolve.solve_guarded(solve, None, None, guess, None)
    assert [g is None for g in solve.guesses] == ([False, True] if resolved else [False])
    assert solution.strategy == ("cold-resolve+load-continuation" if resolved else strategy)
    assert (solution.solve_time_s, solution.iterations) == ((1.0, 6) if resolved else (0.5, 3))
    cold = _Fake(status, strategy)
    assert cold_resolve.solve_guarded(cold, None, None, None, None).strategy == "load-continuation"
    assert cold.guesses == [None]  # a cold solve is never solved twice
