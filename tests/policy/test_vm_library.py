"""One solve policy, two engines (``policy.vm_library``): with backend "vm", ``model.solve``
evaluates the very Function the C is generated from, so the VM and the compiled backend agree on
every status and every root (to rounding: the same iterates in two engines), cold and guessed,
loaded and not, with the same ``iterations`` (rootfinder calls), ``strategy`` and
``load_continuation``; and ``guess=None`` is the only cold start on both."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen import backend
from ctr_casadi.policy.vm_library import VMLibrary
from ctr_casadi.models import backends

from ..conftest import COLD_HEAVY_ACTUATIONS

LOADS = cc.presets.table3_loads()
LIGHT = cc.Loads(tip_forces={0: (0.0, -0.02, 0.0)})


@pytest.fixture(scope="module")
def model(table2):
    # the model shape of tests/codegen/test_backend.py and test_runtime.py: one library for the three
    return cc.CosseratModel(table2, steps_per_segment=4)


CASES = [(a, loads) for a in list(COLD_HEAVY_ACTUATIONS) + [cc.Actuation((0.0, 0.4, 0.8), (0.12, 0.07, 0.06))]
         for loads in (None, LIGHT, LOADS)]


def solve_on(name, model, actuation, loads, guess=None):
    with backend.using(name):
        return model.solve(actuation, loads, guess=guess)


def test_the_vm_serves_the_models_solve_function(model):
    with backend.using("vm"):
        library = backends.registered().library(model)
    assert isinstance(library, VMLibrary)
    assert library.function.name() == model.name + "_solve"
    assert library.settings == backend.codegen_settings(model)


def test_vm_and_c_agree_on_every_status_and_root(model, compiled):
    statuses = set()
    for actuation, loads in CASES:
        vm, c = solve_on("vm", model, actuation, loads), solve_on("c", model, actuation, loads)
        assert vm.status is c.status and vm.strategy == c.strategy
        assert vm.iterations == c.iterations >= 1 and vm.load_continuation is c.load_continuation
        np.testing.assert_allclose(vm.unknowns, c.unknowns, rtol=0, atol=1e-10)
        np.testing.assert_allclose(vm.tip_position, c.tip_position, rtol=0, atol=1e-12)
        assert vm.stable is c.stable
        statuses.add((vm.status, vm.strategy))
    # both paths of the policy ran: the direct solve and the ramp (heavy cold starts)
    assert {s for _, s in statuses} >= {"fast-newton", "fast-newton+load-continuation"}


def test_a_guessed_solve_is_the_solve_from_the_guess_on_both(model, compiled):
    """A guessed VM solve is the generated solve with cold_start = 0; the compiled backend runs its
    warm step, which (from the cold root of a nearby configuration) reaches the same root."""
    for actuation, loads in CASES[:4]:
        cold = solve_on("vm", model, actuation, loads)
        near = cc.Actuation(alpha=np.asarray(actuation.alpha) + 0.01, beta=actuation.beta)
        vm = solve_on("vm", model, near, loads, guess=cold.unknowns)
        c = solve_on("c", model, near, loads, guess=cold.unknowns)
        assert vm.converged and c.converged
        assert vm.strategy == "fast-newton" and c.strategy.startswith("warm-step-")
        np.testing.assert_allclose(vm.tip_position, c.tip_position, rtol=0, atol=1e-9)


def test_an_all_zero_guess_is_not_the_cold_start_in_c(model, compiled):
    """The generated solve's ``cold_start`` input decides, not the values of z0: under the Table 3
    loads (load number above 1) the cold start skips the direct solve, an all-zero guess does not."""
    actuation = COLD_HEAVY_ACTUATIONS[0]
    assert model.load_number(actuation, LOADS) > model.settings.cold_start_load_number
    generated = backend.compiled_library(model)
    q, w = model.encode(actuation, LOADS)[:2]
    zeros = np.zeros(model.n_unknowns)
    counts = {}
    for cold in (1.0, 0.0):
        workspace = generated.evaluate("solve", q=q, w=w, p=generated.design_vector, z0=zeros, cold_start=cold)
        counts[cold] = tuple(int(np.asarray(workspace.out(name)).ravel()[0]) for name in ("solves", "load_continuation"))
    cold_solves, guessed_solves = counts[1.0][0], counts[0.0][0]
    assert counts[1.0][1] == 1  # the cold start followed the load
    # the guess tried direct Newton first: one rootfinder call more whenever it fell back to the ramp
    assert guessed_solves == (cold_solves + 1 if counts[0.0][1] else 1)
