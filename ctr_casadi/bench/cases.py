"""What the benchmark runs: its settings, the models (columns), the warm path and the batch's
configurations."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..apps.ordering import hilbert_order
from ..codegen import CodegenSettings
from ..description.loads import Loads
from ..description.robot import Actuation, Robot, invalid_actuations
from ..description.validation import count, setting, validate_fields
from ..models.cosserat import CosseratModel
from ..models.pcs import PCSModel


@dataclass(frozen=True)
class BenchSettings:
    """What the benchmark measures and how often."""

    path_steps: int = setting(200, count(2))
    """Actuation steps of the warm path."""
    repeats: int = setting(5, count(1))
    """Repetitions of the path in the C harness (the median is over all calls)."""
    cold_every: int = setting(10, count(1))
    """Cold solves at every this-many-th configuration of the path."""
    batch_size: int = setting(4000, count(1))
    """Configurations of the vector batch."""
    batch_density: int = setting(1_000_000, count(1))
    """The vector batch is a contiguous slice, in Hilbert order, of this many random
    configurations: its neighbours are as far apart as in a workspace sweep of that size."""
    threads: int = setting(2, count(1))
    """Threads of the vector batch."""
    baseline_calls: int = setting(50, count(1))
    """Calls of the baseline (one C residual evaluation) per repetition."""

    def __post_init__(self):
        validate_fields(self)


#: The quick smoke run's settings (``--quick``).
QUICK = BenchSettings(path_steps=10, repeats=1, cold_every=10, batch_size=300, batch_density=100_000, baseline_calls=10)
#: The vector batch's load: the workspace sweep's 0.02 N along -y on the innermost tube's tip.
BATCH_LOADS = Loads(tip_forces={0: (0.0, -0.02, 0.0)})

#: Every benchmarked model, by column label (the Table 2 robot is passed in).
MODEL_CASES = {
    "PCS o1, 5 pcs": lambda r: PCSModel(r, pieces_per_section=5, order=1),
    "PCS o1, 10 pcs": lambda r: PCSModel(r, pieces_per_section=10, order=1),
    "PCS o2, 5 pcs": lambda r: PCSModel(r, pieces_per_section=5, order=2),
    "PCS o2, 10 pcs": lambda r: PCSModel(r, pieces_per_section=10, order=2),
    # studies/default_model: the one model under 0.01 % mean J_e at the default's cost
    "PCS o4, 3 pcs": lambda r: PCSModel(r, pieces_per_section=3, order=4),
    # The controller case: Table 3 has tip forces only, so no point-force slots (the default 2
    # slots add 2 zero-length segments, i.e. 10 of 40 pieces at 5 pieces per section).
    "PCS o2, 5 pcs, 0 slots": lambda r: PCSModel(r, pieces_per_section=5, order=2, point_force_slots=0),
    "Cosserat, 40 steps": lambda r: CosseratModel(r, steps_per_segment=40),
    "Cosserat, 40 steps, 0 slots": lambda r: CosseratModel(r, steps_per_segment=40, point_force_slots=0),
    # RK4 is 4th order: 12 steps per segment reach 1 um tip accuracy here at 0.3x the cost of 40.
    "Cosserat, 12 steps, 0 slots": lambda r: CosseratModel(r, steps_per_segment=12, point_force_slots=0),
}
#: A small model for smoke tests (not in the full table): the test suite's Cosserat model.
SMOKE_CASES = {"Cosserat, 4 steps": lambda r: CosseratModel(r, steps_per_segment=4)}
#: The column of ``--quick``.
QUICK_CASE = "PCS o2, 5 pcs, 0 slots"

#: Forward directions per derivative call, per model family, chosen by measurement: PCS
#: Jacobians are fastest with all directions at once; for Cosserat 2 at a time is slightly
#: faster and keeps the C under 2 MB.
DERIVATIVE_DIRECTIONS = {"PCS": 64, "Cosserat": 2}

#: Exposed lengths l_i = L_i - beta_i of the batch's random configurations [m] (the ranges of
#: the studies' random Table 2 configurations).
EXPOSED_RANGES = np.array([[0.090, 0.160], [0.060, 0.110], [0.030, 0.070]])


def codegen_directions(label: str) -> int:
    """``derivative_directions`` of a model column's library."""
    for prefix, value in DERIVATIVE_DIRECTIONS.items():
        if label.startswith(prefix):
            return value
    return CodegenSettings().derivative_directions


def actuation_path(steps: int) -> list[Actuation]:
    """Start (0, 0.4, 0.8) rad, (120, 70, 60) mm; per step alpha_i += 0.01 rad, beta_i -= 0.05 mm."""
    return [
        Actuation(alpha=tuple(a + 0.01 * k for a in (0.0, 0.4, 0.8)), beta=tuple(b - 5e-5 * k for b in (0.12, 0.07, 0.06)))
        for k in range(steps)
    ]


def random_configurations(size: int, robot: Robot, seed: int = 0) -> np.ndarray:
    """(size, 6) random valid actuations [alpha | beta] of a 3-tube robot: alpha uniform in
    [-pi, pi], exposed lengths uniform in ``EXPOSED_RANGES``, invalid draws dropped."""
    rng = np.random.default_rng(seed)
    lengths = np.array([tube.length for tube in robot.tubes])
    rows, have = [], 0
    while have < size:
        draws = 5 * (size - have) + 64
        Q = np.hstack([rng.uniform(-np.pi, np.pi, (draws, 3)),
                       lengths - rng.uniform(EXPOSED_RANGES[:, 0], EXPOSED_RANGES[:, 1], (draws, 3))])
        rows.append(Q[~invalid_actuations(Q, robot)])
        have += len(rows[-1])
    return np.ascontiguousarray(np.vstack(rows)[:size])


def workspace_slice(size: int, robot: Robot, density: int, seed: int = 0) -> np.ndarray:
    """``size`` configurations from the middle of the Hilbert order of ``density`` random ones
    (at least ``size``): a batch as dense as a sweep of ``density`` configurations."""
    Q = random_configurations(max(size, density), robot, seed)
    middle = (len(Q) - size) // 2
    return np.ascontiguousarray(Q[hilbert_order(Q)[middle:middle + size]])
