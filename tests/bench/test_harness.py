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
