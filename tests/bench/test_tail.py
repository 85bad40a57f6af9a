"""The latency-tail bookkeeping (``ctr_casadi.bench.tail``) on made-up timings: nearest-rank
percentiles, the stages of the tail steps, the evaluation counts of each step (nothing compiled)."""

import numpy as np
import pytest

from ctr_casadi.bench.tail import evaluation_cells, percentiles, tail_cells, tail_table
from ctr_casadi.bench.walks import WalkSettings
from ctr_casadi.codegen import CodegenSettings


def test_percentiles_are_nearest_rank():
    times = np.random.default_rng(1).permutation(np.arange(1.0, 1001.0))  # 1..1000 us, shuffled
    cells = percentiles(times)
    assert cells == {"p50": 500.5, "p99": 990.0, "p99.9": 999.0, "max": 1000.0}


def test_the_tail_steps_report_their_stage():
    times = np.full(1000, 10.0)
    stages = np.zeros(1000, dtype=int)
    times[[3, 500]], stages[[3, 500]] = (50.0, 400.0), (1, 2)  # two slow steps: a fresh J, a full solve
    times[7] = 20.0  # a slow chord step
    cells = tail_cells(times, stages)
    assert cells["p50"] == 10.0 and cells["max"] == 400.0 and cells["max / p50"] == 40.0
    assert cells["p99"] == 10.0 and cells["p99.9"] == 50.0
    assert cells["stages 0/1/2"] == "998/1/1" and cells["stages above p99"] == "1/1/1"
    assert cells["slowest step's stage"] == 2
    failed = tail_cells(times, np.where(np.arange(1000) == 500, -1, stages))
    assert failed["stages 0/1/2"] == "998/1/0 (+1 failed)" and failed["slowest step's stage"] == -1


def test_evaluations_per_step_follow_the_stages():
    settings = CodegenSettings(warm_chord_iterations=4, warm_step_full_solve=False)
    # stage 0 after 3 chord steps: 4 residuals; stage 1 after 2: 5 + 3 residuals and 1 Jacobian
    cells = evaluation_cells(np.array([0, 1, 0]), np.array([3, 2, 1]), settings)
    assert cells["residuals per step (mean / max)"] == f"{(4 + 8 + 2) / 3:.2f} / 8"
    assert cells["Jacobians per step (mean / max)"] == f"{1 / 3:.3f} / 1"
    assert cells["residuals p50 / p99 / p99.9"] == "4 / 8 / 8"  # of 2, 4, 8
    assert cells["bound (residuals / Jacobians)"] == "10 / 1"
    # stage 2 counts its own iterations: left out of the means
    unbounded = evaluation_cells(np.array([0, 2]), np.array([3, -1]), CodegenSettings())
    assert unbounded["residuals per step (mean / max)"] == "4.00 / 4"
    assert unbounded["bound (residuals / Jacobians)"] == "none (full solve on)"


def test_the_table_has_a_row_per_run():
    cells = tail_cells(np.arange(1.0, 101.0), np.zeros(100, dtype=int))
    row = {"robot": "Table 2", "model": "M", "runner": "C warm step, bounded, cpu", "converged": "100/100",
           "load": (0.5, 0.6, 0.7, 0.8, 0.6, 0.7), **cells}
    text = tail_table([row], [], WalkSettings(steps=100))
    (line,) = [line for line in text.splitlines() if line.startswith("| Table 2 |")]
    assert "| 100/100 | 50.5 | 99.0 | 100.0 | 100.0 |" in line and line.endswith("| 0.50 -> 0.80 |")
    assert "n/a" in line  # no evaluation counts were given for this row
