"""The compiled backend's judgement certifies (``ModelLibrary.certificate``, ``CompiledBackend._judge``):
issue 20's table -- a straight rod (OD 0.5 mm, 100 mm, E 70 GPa) under 0.5 N along +x, F l^2 / EI
= 23, Cosserat-40 -- on the VM and in C: the looped root (tip (-18.42, 16.21) mm, one negative
eigenvalue of the link rod's energy Hessian: tests/models/test_certificate.py) is UNSTABLE with
the arc length of its conjugate point, on both backends; the load-path root is certified; and a
guessed ``model.solve`` that lands on the looped root is solved again cold (models.cold_resolve)."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen import backend
from ctr_casadi.codegen.backend import solve_without_cold_resolve

from ..conftest import LOAD_PATH_TIP_MM, LOOPED_TIP_MM, SAME_ROOT

@pytest.fixture(scope="module")
def compiled(build_dir):
    """The C backend without the VM rescue: every row below is the library's own answer."""
    previous = backend.configure(backend="c", build_dir=str(build_dir))
    yield
    backend.configure(previous)


def assert_looped_and_unstable(solution):
    np.testing.assert_allclose(solution.tip_position[[0, 2]] * 1e3, LOOPED_TIP_MM, atol=0.01)
    assert solution.residual_norm <= 1e-8  # a root ...
    assert solution.status is cc.SolveStatus.UNSTABLE and solution.stable is False  # ... not certified
    assert not solution.converged and solution.certificate_margin <= 0
    assert "conjugate point at s = 67.500 mm" in solution.reason  # the VM's node (40 steps: 2.5 mm)


def test_the_looped_root_is_unstable_on_the_vm(looping_rod, looping_rod_problem):
    with backend.using("vm"):  # the guessed solve before model.solve's cold re-solve
        assert_looped_and_unstable(solve_without_cold_resolve(looping_rod, *looping_rod_problem, 1e-9 * np.ones(looping_rod.n_unknowns)))


def test_issue_table_in_c(looping_rod, looping_rod_problem, compiled):
    """The C rows: cold, and (C's rule for an all-zero guess today) zeros, reach the load-path
    root, certified with the VM's margin; the warm step from 1e-9 * ones lands on the looped root:
    UNSTABLE, so model.solve solves it again on the generated cold path."""
    with backend.using("vm"):
        reference = looping_rod.solve(*looping_rod_problem)
    for guess in (None, np.zeros(looping_rod.n_unknowns)):
        solution = looping_rod.solve(*looping_rod_problem, guess=guess)
        np.testing.assert_allclose(solution.tip_position[[0, 2]] * 1e3, LOAD_PATH_TIP_MM, atol=0.01)
        assert solution.status is cc.SolveStatus.CONVERGED and solution.stable is True
        assert solution.certificate_margin == pytest.approx(reference.certificate_margin, rel=1e-6)
    guess = 1e-9 * np.ones(looping_rod.n_unknowns)
    looped = looping_rod.__dict__["_compiled_backend"].warm_solve(*looping_rod_problem, guess)  # the step's own answer
    assert looped.strategy == "failed"
    assert_looped_and_unstable(looped)
    solution = looping_rod.solve(*looping_rod_problem, guess=guess)
    assert solution.strategy == "cold-resolve+fast-newton+load-continuation"  # in C, not a VM rescue
    assert solution.status is cc.SolveStatus.CONVERGED and solution.stable is True
    np.testing.assert_allclose(solution.tip_position[[0, 2]] * 1e3, LOAD_PATH_TIP_MM, atol=0.01)
    assert np.linalg.norm(solution.tip_position - reference.tip_position) <= SAME_ROOT  # the VM's cold root


def test_a_warm_step_from_a_certified_root_inherits_and_a_foreign_guess_is_certified(looping_rod, looping_rod_problem, compiled):
    """A stage-0 step continuing the previous converged step is not re-certified (nan margin);
    a guess that is not that step's unknowns restarts the stepper and is certified."""
    first = looping_rod.solve(*looping_rod_problem)
    nearby = cc.Loads(tip_forces={0: (0.499, 0.0, 0.0)})
    warm = looping_rod.solve(looping_rod_problem[0], nearby, guess=first.unknowns)  # a fresh guess: certified
    assert warm.status is cc.SolveStatus.CONVERGED and warm.certificate_margin > 0
    chained = looping_rod.solve(looping_rod_problem[0], looping_rod_problem[1], guess=warm.unknowns)
    assert chained.status is cc.SolveStatus.CONVERGED and chained.strategy == "warm-step-0"
    assert np.isnan(chained.certificate_margin) and chained.stable is True
