"""One Python model shared by 4 threads gives the results of a sequential run: the same unknowns,
convergence, strategy and iteration counts (the rootfinder's stats are read under the same lock
as its call, so one thread's count never mixes into another's)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

import ctr_casadi as cc
from studies.common import random_table2_configurations


def _solve_all(model, configurations, loads, threads: int):
    def work(actuation):
        cold = model.solve(actuation, loads)
        warm = model.solve(actuation, loads, guess=cold.unknowns)
        return cold, warm

    if threads == 1:
        return [work(a) for a in configurations]
    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(work, configurations))


def test_one_model_shared_by_four_threads_matches_a_sequential_run():
    robot, loads = cc.presets.table2(), cc.presets.table3_loads()
    configurations = random_table2_configurations(12, seed=2)
    sequential = _solve_all(cc.PCSModel(robot, point_force_slots=0), configurations, loads, threads=1)
    # a fresh model: its lazily built Functions and solver are first built under contention too
    threaded = _solve_all(cc.PCSModel(robot, point_force_slots=0), configurations, loads, threads=4)
    iterations = set()
    for pair_a, pair_b in zip(sequential, threaded):
        for a, b in zip(pair_a, pair_b):
            assert (a.converged, a.strategy, a.iterations) == (b.converged, b.strategy, b.iterations)
            np.testing.assert_array_equal(a.unknowns, b.unknowns)
            np.testing.assert_array_equal(a.tip_position, b.tip_position)
            assert a.residual_norm == b.residual_norm
            iterations.add(a.iterations)
    assert len(iterations) > 2  # the solves differ, so a mixed-up count would show
