"""A guess never buys an unstable root (``models.cold_resolve``), in the VM: issue 20's rod (OD
0.5 mm, 100 mm, E 70 GPa, 0.5 N along +x: F l^2 / EI = 23, Cosserat-40), whose direct Newton from
a zero guess lands on the looped root (UNSTABLE: a conjugate point, tests/models/test_certificate.py),
is solved again cold and comes back on the load path, certified; a guessed root the det sign
refutes is solved again too, and an answer the load ramp (the cold path) already gave is not
solved twice."""

import math

import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen.backend import solve_without_cold_resolve, using

from ..conftest import LOAD_PATH_TIP_MM, LOOPED_TIP_MM

def test_a_zero_guess_onto_the_looped_root_is_solved_again_cold(looping_rod, looping_rod_problem):
    zeros = np.zeros(looping_rod.n_unknowns)
    with using("vm"):
        guessed = solve_without_cold_resolve(looping_rod, *looping_rod_problem, zeros)  # what the guess alone buys
        solution = looping_rod.solve(*looping_rod_problem, guess=zeros)
        cold = looping_rod.solve(*looping_rod_problem)
    np.testing.assert_allclose(guessed.tip_position[[0, 2]] * 1e3, LOOPED_TIP_MM, atol=0.01)
    assert guessed.status is cc.SolveStatus.UNSTABLE and guessed.strategy == "failed"
    assert guessed.residual_norm <= looping_rod.settings.tolerance and guessed.certificate_margin <= 0
    np.testing.assert_allclose(solution.tip_position[[0, 2]] * 1e3, LOAD_PATH_TIP_MM, atol=0.01)
    assert solution.status is cc.SolveStatus.CONVERGED and solution.stable is True
    assert solution.certificate_margin > 0
    assert solution.strategy == "cold-resolve+" + cold.strategy == "cold-resolve+fast-newton+load-continuation"
    np.testing.assert_array_equal(solution.unknowns, cold.unknowns)  # the cold path's own answer
    assert solution.iterations == guessed.iterations + cold.iterations


def fork_model():
    inner = cc.Tube(0.4e-3, 0.8e-3, 0.2, 0.1, 6.0, 70e9, 26e9)
    outer = cc.Tube(0.9e-3, 1.01e-3, 0.2, 0.1, 6.0, 70e9, 26e9)
    return cc.CosseratModel(cc.Robot((inner, outer)), steps_per_segment=10)


def test_a_det_sign_unstable_guess_is_solved_again_once():
    """The symmetric fork (alpha = (pi/2, -pi/2)): its symmetric root has the other det sign. As a
    guess of the unloaded problem (direct Newton keeps it) it is solved again cold, and the cold
    answer, UNSTABLE as well, is returned as it is; under a load the solve already went on by
    the load ramp from the unloaded robot solved from zeros (the cold path), and that answer is
    not re-solved."""
    model = fork_model()
    actuation = cc.Actuation((math.pi / 2, -math.pi / 2), (0.2, 0.2))
    with using("vm"):
        for loads, strategy in ((None, "cold-resolve+failed"), (cc.Loads(tip_forces={0: (0.0, 0.02, 0.0)}),
                                                                "failed")):
            cold = model.solve(actuation, loads)
            guessed = model.solve(actuation, loads, guess=cold.unknowns)
            assert cold.status is guessed.status is cc.SolveStatus.UNSTABLE
            assert guessed.strategy == strategy and guessed.stable is False
            np.testing.assert_array_equal(guessed.unknowns, cold.unknowns)
