"""The tail benchmark's inputs: the robots under load and random actuator walks on them.

A walk is what a controller's setpoints do at 1 kHz when nobody plans them: every step adds a
Gaussian increment to every joint (``alpha_step`` rad and ``beta_step`` m standard deviation, the
bench path's per-step sizes), kept in a box of exposed lengths and in the valid set by reflection
(a step that would leave either is taken backwards, and skipped if that leaves too). The box
bounds every alpha_i too: an unbounded walk turns the tubes against each other until the robot
snaps (measured: the Table 2 robot under the Table 3 forces after 84 513 steps of the default
walk), and a controller's tail is measured on its stable workspace."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..description import presets
from ..description.loads import Loads
from ..description.robot import Robot, invalid_actuations
from ..description.validation import count, positive, setting, validate_fields


@dataclass(frozen=True)
class WalkRobot:
    """A robot of the tail benchmark with its load and the box its walks stay in."""

    label: str
    """Row label (e.g. "Table 2")."""
    robot: Robot
    """The robot."""
    loads: Loads
    """The load every step is solved under."""
    start: tuple[float, ...]
    """The walk's first actuation vector [alpha | beta]."""
    exposed: tuple[tuple[float, float], ...]
    """Per tube, innermost first, the (lowest, highest) exposed length l_i = L_i - beta_i [m] of
    the walk."""
    alpha: tuple[float, float] = (-1.0, 1.0)
    """The (lowest, highest) alpha_i of every tube [rad]."""


def walk_robots() -> list[WalkRobot]:
    """Table 2 under the Table 3 tip forces, the bench path's start, 100-160, 60-110 and 40-80 mm
    exposed; Table 5 under Table 3's forces on tubes 1 and 2, the Table 6 start, 20 mm either side
    of its exposed lengths; every alpha_i within +-1 rad."""
    table3 = presets.table3_loads()
    two = Loads(tip_forces={k: table3.tip_forces[k] for k in (0, 1)})
    return [
        WalkRobot("Table 2", presets.table2(), table3, (0.0, 0.4, 0.8, 0.12, 0.07, 0.06),
                  ((0.100, 0.160), (0.060, 0.110), (0.040, 0.080))),
        WalkRobot("Table 5", presets.table5(), two, (0.0, 0.0, 0.195, 0.115), ((0.075, 0.115), (0.035, 0.075))),
    ]


@dataclass(frozen=True)
class WalkSettings:
    """How long and how fast the random actuator walks are."""

    steps: int = setting(100_000, count(2))
    """Actuations per walk (the first is the start)."""
    alpha_step: float = setting(0.01, positive())
    """Standard deviation of each alpha_i's increment per step [rad]."""
    beta_step: float = setting(5e-5, positive())
    """Standard deviation of each beta_i's increment per step [m]."""
    seed: int = setting(0, count(0))
    """Seed of the increments (numpy's default generator)."""

    def __post_init__(self):
        validate_fields(self)


def _inside(q: np.ndarray, lengths: np.ndarray, low: np.ndarray, high: np.ndarray, where: WalkRobot) -> bool:
    n = len(lengths)
    exposed, (a_low, a_high) = lengths - q[n:], where.alpha
    return bool(np.all(exposed >= low) and np.all(exposed <= high) and np.all(q[:n] >= a_low)
                and np.all(q[:n] <= a_high) and not invalid_actuations(q[None], where.robot)[0])


def random_walk(where: WalkRobot, settings: WalkSettings) -> np.ndarray:
    """(steps, 2n) valid actuation vectors [alpha | beta]: the start, then one reflected Gaussian
    increment per step (module docstring). Raises ValueError if the start is outside the box."""
    robot, n = where.robot, where.robot.n_tubes
    lengths = np.array([tube.length for tube in robot.tubes])
    low, high = (np.array([box[k] for box in where.exposed]) for k in (0, 1))
    q = np.array(where.start, dtype=float)
    if not _inside(q, lengths, low, high, where):
        raise ValueError(f"start: the walk's start of {where.label} is not a valid actuation inside its box")
    rng = np.random.default_rng(settings.seed)
    scale = np.r_[np.full(n, settings.alpha_step), np.full(n, settings.beta_step)]
    increments = rng.standard_normal((settings.steps - 1, 2 * n)) * scale
    walk = np.empty((settings.steps, 2 * n))
    walk[0] = q
    for k, dq in enumerate(increments, start=1):
        for candidate in (q + dq, q - dq):
            if _inside(candidate, lengths, low, high, where):
                q = candidate
                break
        walk[k] = q
    return walk
