"""The random configurations of the cold-start study: valid actuations of the Table 2 and Table 5
robots and random loads (tip forces up to twice the Table 3 magnitudes in random directions, with
and without gravity and a distributed force), drawn as arrays from one seeded numpy Generator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import ctr_casadi as cc
from ctr_casadi.description.robot import invalid_actuations
from studies.common import DISTRIBUTED_FORCE, TABLE2_EXPOSED_RANGES

#: Exposed lengths l_i = L_i - beta_i of the random Table 5 configurations [m] (rows: tubes 1, 2):
#: the Table 6 paths run l_1 from 95 to 125 mm and l_2 from 40 to 65 mm; we draw wider.
TABLE5_EXPOSED_RANGES = np.array([[0.060, 0.160], [0.030, 0.110]])

#: Table 3's tip-force magnitudes [N] (tubes 1, 2, 3); a Table 5 robot takes the first two.
TABLE3_FORCE_MAGNITUDES = np.array([np.linalg.norm(f) for _, f in sorted(cc.presets.table3_loads().tip_forces.items())])

#: Largest tip force, as a multiple of the Table 3 magnitude of that tube.
FORCE_FACTOR = 2.0

#: The four load cases: (gravity, distributed force) on top of the random tip forces.
LOAD_CASES = {"tip": (False, False), "tip+gravity": (True, False), "tip+distributed": (False, True),
              "tip+gravity+distributed": (True, True)}


@dataclass(frozen=True)
class StudyRobot:
    """A robot of the study and the ranges its random actuations are drawn from."""

    label: str
    robot: cc.Robot
    exposed_ranges: np.ndarray


def study_robots() -> dict:
    """{"table2": ..., "table5": ...}."""
    return {"table2": StudyRobot("table2", cc.presets.table2(), TABLE2_EXPOSED_RANGES),
            "table5": StudyRobot("table5", cc.presets.table5(), TABLE5_EXPOSED_RANGES)}


def random_actuations(robot: StudyRobot, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` valid actuations (count, 2n) [alpha | beta]: alpha_i uniform in [-pi, pi], the
    exposed lengths uniform in ``robot.exposed_ranges``, redrawn until every rule of
    docs/conventions.md holds (checked as arrays by ``invalid_actuations``)."""
    n = robot.robot.n_tubes
    lengths = np.array([tube.length for tube in robot.robot.tubes])
    low, high = robot.exposed_ranges[:, 0], robot.exposed_ranges[:, 1]
    blocks, have = [], 0
    while have < count:
        u = rng.random((5 * (count - have) + 64, 2 * n))
        Q = np.hstack([-np.pi + 2 * np.pi * u[:, n:], lengths - (low + (high - low) * u[:, :n])])
        Q = Q[~invalid_actuations(Q, robot.robot)]
        blocks.append(Q)
        have += len(Q)
    return np.vstack(blocks)[:count]


def random_direction(rng: np.random.Generator) -> np.ndarray:
    """A unit vector uniform on the sphere."""
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_loads(n_tubes: int, case: str, rng: np.random.Generator) -> cc.Loads:
    """Tip force on every tube, magnitude uniform in [0, FORCE_FACTOR x Table 3's], direction
    uniform; plus gravity (``cc.DEFAULT_GRAVITY``) and ``DISTRIBUTED_FORCE`` (1 N/m along -y) when
    the ``case`` (a key of ``LOAD_CASES``) says so."""
    gravity, distributed = LOAD_CASES[case]
    magnitudes = FORCE_FACTOR * TABLE3_FORCE_MAGNITUDES[:n_tubes] * rng.random(n_tubes)
    forces = {i: tuple(float(m) * random_direction(rng)) for i, m in enumerate(magnitudes)}
    return cc.Loads(tip_forces=forces, gravity=cc.DEFAULT_GRAVITY if gravity else None,
                    distributed_force=DISTRIBUTED_FORCE if distributed else None)


def configurations(robot: StudyRobot, count: int, seed: int) -> list[tuple[cc.Actuation, str, cc.Loads]]:
    """``count`` (actuation, load case, loads) of ``robot``; the load cases take turns."""
    rng = np.random.default_rng([seed, robot.robot.n_tubes])
    Q = random_actuations(robot, count, rng)
    cases = list(LOAD_CASES)
    out = []
    for k, q in enumerate(Q):
        case = cases[k % len(cases)]
        out.append((cc.Actuation.from_q(q), case, random_loads(robot.robot.n_tubes, case, rng)))
    return out
