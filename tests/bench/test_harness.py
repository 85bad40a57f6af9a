"""The C timing harness (``examples/c/bench_harness.c``) feeds each mode's calls what its mode
says: in ``warm`` mode the previous call's z is the next call's guess z0 and the record's
``cold_start`` stays as given (a review found it overwriting ``cold_start`` once the solves took
that input after z0: every "warm" call was then a cold solve)."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.bench.harness import compile_harness, records, run_harness
from ctr_casadi.policy.settings import find_compiler


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_warm_mode_carries_z_into_z0_and_keeps_cold_start(build_dir):
    model = cc.CosseratModel(cc.presets.table2(), steps_per_segment=4)  # the suite's small library
    generated = cc.codegen.generate(model, out_dir=build_dir)
    loads = cc.presets.table3_loads()  # load number above 1: a cold start would skip the direct solve
    actuations = [cc.Actuation((0.01 * k, 0.4, 0.8), (0.12, 0.07, 0.06)) for k in range(4)]
    root = generated.solve(actuations[0], loads)
    assert root.converged
    rows = []
    for k, actuation in enumerate(actuations):
        q, w, p = model.encode(actuation, loads)
        rows.append({"q": q, "w": w, "p": p, "z0": root.unknowns if k == 0 else np.zeros(model.n_unknowns),
                     "cold_start": 0.0})
    harness = compile_harness(build_dir, find_compiler())
    stats, out = run_harness(harness, generated, "solve", records(generated, "solve", rows), "warm", 1)
    assert stats["converged"] == len(rows)
    # every call is the direct solve from the previous root: one rootfinder call, no ramp
    np.testing.assert_array_equal(out["solves"].ravel(), np.ones(len(rows)))
    np.testing.assert_array_equal(out["load_continuation"].ravel(), np.zeros(len(rows)))


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_extrapolating_modes_reach_the_same_roots_in_fewer_chord_steps(build_dir):
    """carry2 / carry3 / carry4 extrapolate z0 from the previous calls (linear, quadratic, cubic):
    on a smooth path each finds the same roots as carry (z carried as is) and, the better the
    guess, the fewer the chord steps; a wrong extrapolation formula would cost steps, not roots."""
    model = cc.CosseratModel(cc.presets.table2(), steps_per_segment=4)  # the suite's small library
    generated = cc.codegen.generate(model, out_dir=build_dir)
    loads = cc.presets.table3_loads()
    actuations = [cc.Actuation((0.01 * k, 0.4, 0.8), (0.12 - 5e-5 * k, 0.07, 0.06)) for k in range(30)]
    start = generated.solve(actuations[0], loads).unknowns
    rows = [{**dict(zip("qwp", model.encode(a, loads))), "z0": start, "J0": np.zeros((model.n_unknowns,) * 2)}
            for a in actuations]
    harness = compile_harness(build_dir, find_compiler())
    steps, roots = {}, {}
    for mode in ("carry", "carry2", "carry3", "carry4"):
        stats, out = run_harness(harness, generated, "warm_step", records(generated, "warm_step", rows), mode, 1)
        assert stats["converged"] == len(rows), mode
        assert set(out["stage"][5:, 0].astype(int)) == {0}, mode  # chord steps with the carried J only
        steps[mode], roots[mode] = int(out["chord_steps"][5:, 0].sum()), out["z"]
    for mode in ("carry2", "carry3", "carry4"):
        np.testing.assert_allclose(roots[mode], roots["carry"], atol=1e-7)
    assert steps["carry"] > steps["carry2"] > steps["carry3"] > steps["carry4"], steps
