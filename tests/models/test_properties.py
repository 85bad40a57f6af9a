"""Property tests (hypothesis) on random robots of 1 to 6 nested tubes under random actuation and
loads: a solve either returns a Solution or raises ValueError (invalid input), never anything
else; a converged solution is finite; and at a converged solution the base moment balances the
applied point loads (global equilibrium of the exposed robot, ``references.base_moment_balance``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import ctr_casadi as cc
from tests.references import base_moment_balance

PROPERTY_SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MM = 1e-3


@st.composite
def nested_robots(draw, max_tubes: int = 6):
    """A valid robot of 1..max_tubes tubes (innermost first): each tube's inner diameter is above
    the previous outer one, lengths shrink outward."""
    n = draw(st.integers(1, max_tubes))
    inner = draw(st.floats(0.0, 0.5)) * MM
    tubes, length = [], draw(st.floats(150.0, 300.0)) * MM
    for _ in range(n):
        outer = inner + draw(st.floats(0.05, 0.3)) * MM
        curved = draw(st.floats(0.0, 1.0)) * 0.6 * length
        tubes.append(cc.Tube(inner, outer, length - curved, curved, draw(st.floats(-15.0, 15.0)),
                             draw(st.floats(30e9, 90e9)), draw(st.floats(10e9, 35e9))))
        inner = outer + draw(st.floats(0.01, 0.2)) * MM
        length *= draw(st.floats(0.4, 0.9))
    return cc.Robot(tuple(tubes))


@st.composite
def valid_actuations(draw, robot: cc.Robot):
    """beta_1 >= ... >= beta_n >= 0 and l_1 >= ... >= l_n > 0 (docs/conventions.md)."""
    n = robot.n_tubes
    lengths = [t.length for t in robot.tubes]
    beta = [0.0] * n
    beta[-1] = draw(st.floats(0.0, 0.8)) * lengths[-1]
    for i in range(n - 2, -1, -1):  # beta_i - beta_{i+1} in [0, L_i - L_{i+1}] keeps the tips ordered
        beta[i] = beta[i + 1] + draw(st.floats(0.0, 1.0)) * (lengths[i] - lengths[i + 1])
    alpha = draw(st.lists(st.floats(-np.pi, np.pi), min_size=n, max_size=n))
    return cc.Actuation(tuple(alpha), tuple(beta))


def vectors(bound: float):
    return st.tuples(*[st.floats(-bound, bound)] * 3)


@st.composite
def point_loads(draw, n_tubes: int):
    """Tip forces on some tubes and maybe a tip moment (loads whose balance is exact)."""
    tubes = draw(st.lists(st.integers(0, n_tubes - 1), unique=True, max_size=n_tubes))
    forces = {i: draw(vectors(0.05)) for i in tubes}
    moment = draw(st.one_of(st.none(), vectors(1e-3)))
    return cc.Loads(tip_forces=forces, tip_moment=moment)


def _model(kind: str, robot):
    if kind == "pcs":
        return cc.PCSModel(robot, pieces_per_section=2, point_force_slots=0)
    return cc.CosseratModel(robot, steps_per_segment=4, point_force_slots=0)


#: Of a property run's examples, at least this fraction must converge (for each model), else the
#: checks on converged solutions were hardly exercised (measured in the VM over 30 random runs:
#: 7 to 12 of the 12 examples converged, for PCS and for Cosserat alike).
MIN_CONVERGED_FRACTION = 1 / 3


@pytest.mark.parametrize("kind", ["pcs", "cosserat"])
def test_random_robots_solve_finite_and_in_balance(kind):
    """PCS pieces are exact arcs, so its base moment balances the loads to rounding; Cosserat's
    RK4 carries the moment with an O(h^4) error (1.8e-8 of |M| at 4 steps per segment, 1e-12 at
    40, on a 4-tube example), so there only a finite converged shape is required. The checks hold
    on converged solves only, so enough of the examples must converge (``MIN_CONVERGED_FRACTION``)."""
    solved = []

    @PROPERTY_SETTINGS
    @given(data=st.data())
    def check(data):
        robot = data.draw(nested_robots())
        actuation = data.draw(valid_actuations(robot))
        loads = data.draw(point_loads(robot.n_tubes))
        model = _model(kind, robot)
        sol = model.solve(actuation, loads)
        assert isinstance(sol.converged, bool)
        assert sol.converged == (sol.status is cc.SolveStatus.CONVERGED)
        solved.append(sol.converged)
        if sol.converged:
            for array in (sol.tip_position, sol.tip_rotation, sol.backbone, sol.unknowns, sol.torsion):
                assert np.all(np.isfinite(array))
            if kind == "pcs":
                error, bound = base_moment_balance(model, sol, robot, actuation, loads)
                assert error <= bound

    check()
    assert len(solved) >= PROPERTY_SETTINGS.max_examples // 2, f"{len(solved)} examples ran"
    assert sum(solved) >= MIN_CONVERGED_FRACTION * len(solved), f"{kind}: {sum(solved)} of {len(solved)} converged"


@PROPERTY_SETTINGS
@given(data=st.data())
def test_random_raw_inputs_raise_only_value_error(data):
    """Any numbers for alpha, beta and the loads: a Solution (never a non-finite converged one)
    or a ValueError naming the rule; nothing else escapes."""
    robot = data.draw(nested_robots(max_tubes=3))
    n = robot.n_tubes
    numbers = st.one_of(st.floats(-0.5, 0.5), st.sampled_from([np.nan, np.inf, -np.inf, -1e300, 1e300]))
    model = cc.PCSModel(robot, pieces_per_section=2, point_force_slots=1)
    try:
        actuation = cc.Actuation(tuple(data.draw(st.lists(numbers, min_size=n, max_size=n))),
                                 tuple(data.draw(st.lists(numbers, min_size=n, max_size=n))))
        loads = cc.Loads(tip_forces={data.draw(st.integers(-1, n)): data.draw(st.tuples(numbers, numbers, numbers))},
                         point_forces=[(data.draw(numbers), data.draw(st.tuples(numbers, numbers, numbers)))],
                         gravity=data.draw(st.one_of(st.none(), st.tuples(numbers, numbers, numbers))))
        sol = model.solve(actuation, loads)
    except ValueError:
        return
    assert not sol.converged or (np.all(np.isfinite(sol.tip_position)) and np.all(np.isfinite(sol.backbone)))
