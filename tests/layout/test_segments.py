"""The exposed robot cut at its transition points (``ctr_casadi.layout.segments``), evaluated
numerically through a CasADi Function of (q, w, p) as every model graph uses it: the sorting
network, coincident points, which tubes are present and curved on each segment, and the closed-form
internal force on each segment."""

from __future__ import annotations

import functools
import itertools

import casadi as ca
import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.layout.segments import arc_layout, sorted_network
from ctr_casadi.layout.vectors import DesignVector, LoadVector

from ..conftest import EXACT_ARC, ROUND_OFF
from ..references import circular_arc_chain, internal_force, tubes_at


# --- the sorting network -------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def network(n: int) -> ca.Function:
    values = ca.SX.sym("v", n)
    return ca.Function("sort", [values], [ca.vertcat(*sorted_network([values[k] for k in range(n)]))])


@pytest.mark.parametrize("n", range(1, 11))
def test_network_sorts_every_zero_one_input(n):
    """An n-input comparator network sorts every input iff it sorts all 2^n inputs of 0s and 1s
    (Knuth's 0-1 principle): this is an exhaustive check of the network for n inputs."""
    inputs = np.array(list(itertools.product((0.0, 1.0), repeat=n))).T  # n x 2^n
    outputs = np.asarray(network(n).map(inputs.shape[1])(inputs))
    np.testing.assert_array_equal(outputs, np.sort(inputs, axis=0))


@pytest.mark.parametrize("n", (2, 5, 8, 13))
def test_network_sorts_permutations_with_ties_and_keeps_the_values(n):
    rng = np.random.default_rng(n)
    # ties on purpose: a few distinct values, repeated, some of them not representable in few bits
    pool = np.concatenate([rng.uniform(-1, 1, 3), [0.1, 1 / 3, 1e-300, -7.0]])
    values = rng.choice(pool, n)
    permutations = np.array([rng.permutation(values) for _ in range(200)]).T
    outputs = np.asarray(network(n).map(permutations.shape[1])(permutations))
    # exact: fmin/fmax pass values through, so the output is the sorted input to the bit
    np.testing.assert_array_equal(outputs, np.sort(permutations, axis=0))


def test_network_of_the_reverse_order_needs_every_round():
    n = 9
    descending = np.arange(n, 0, -1, dtype=float)
    np.testing.assert_array_equal(np.asarray(network(n)(descending)).ravel(), np.arange(1, n + 1))


# --- evaluating a layout -------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def layout_function(n_tubes: int, slots: int) -> ca.Function:
    """(q, w, p) -> transition points and every segment's start, end, present, curved,
    force_at_end and force_per_length (one column per segment)."""
    q = ca.SX.sym("q", 2 * n_tubes)
    w = ca.SX.sym("w", LoadVector(n_tubes, slots).size)
    p = ca.SX.sym("p", DesignVector(n_tubes).size)
    layout = arc_layout(q, w, p, n_tubes, slots)
    segments = layout.segments
    columns = {
        "points": ca.vertcat(*layout.transition_points),
        "start": ca.horzcat(*[s.start for s in segments]),
        "end": ca.horzcat(*[s.end for s in segments]),
        "present": ca.horzcat(*[ca.vertcat(*s.present) for s in segments]),
        "curved": ca.horzcat(*[ca.vertcat(*s.curved) for s in segments]),
        "force_at_end": ca.horzcat(*[s.force_at_end for s in segments]),
        "force_per_length": ca.horzcat(*[s.force_per_length for s in segments]),
    }
    return ca.Function("layout", [q, w, p], list(columns.values()), ["q", "w", "p"], list(columns))


def evaluate(robot, actuation, loads, slots=2) -> dict:
    w = LoadVector(robot.n_tubes, slots).encode(loads)
    out = layout_function(robot.n_tubes, slots)(q=actuation.q, w=w, p=robot.design_vector())
    values = {name: np.asarray(value) for name, value in out.items()}
    values["points"] = values["points"].ravel()
    values["start"], values["end"] = values["start"].ravel(), values["end"].ravel()
    return values


def expected_points(robot, actuation, loads, slots=2):
    """The transition points' multiset: tips, curvature starts clipped at 0, every slot's s
    (unused slots sit at s = 0)."""
    starts = [max(t.straight_length - b, 0.0) for t, b in zip(robot.tubes, actuation.beta)]
    positions = [s for s, _ in loads.point_forces] + [0.0] * (slots - len(loads.point_forces))
    return np.sort(np.concatenate([starts, actuation.tip_arc_lengths(robot), positions]))


def check_layout(robot, actuation, loads, slots=2):
    """Every property the models rely on, against tests.references; returns the evaluation."""
    got = evaluate(robot, actuation, loads, slots)
    # the segments tile [0, last point] in order
    np.testing.assert_allclose(got["points"], expected_points(robot, actuation, loads, slots), rtol=0, atol=ROUND_OFF)
    assert np.all(np.diff(got["points"]) >= 0)
    assert got["start"][0] == 0.0
    np.testing.assert_array_equal(got["start"][1:], got["end"][:-1])
    np.testing.assert_array_equal(got["end"], got["points"])
    scale = max(1.0, np.abs(got["force_at_end"]).max())
    for j, (start, end) in enumerate(zip(got["start"], got["end"])):
        mid = 0.5 * (start + end)
        present, curved = tubes_at(robot, actuation, mid)
        np.testing.assert_array_equal(got["curved"][:, j], curved, err_msg=f"segment {j} [{start}, {end}]")
        if end > start:
            np.testing.assert_array_equal(got["present"][:, j], present, err_msg=f"segment {j} [{start}, {end}]")
            samples = (start + 0.25 * (end - start), mid, end - 0.25 * (end - start))
        else:
            # a zero-length segment at a tip keeps the tubes ending there: some tube is always present
            tips = actuation.tip_arc_lengths(robot)
            np.testing.assert_array_equal(got["present"][:, j], tips >= mid, err_msg=f"segment {j} at {mid}")
            samples = (mid,)
        weight = np.array([t.area * t.density for t in robot.tubes]) @ got["present"][:, j]
        per_length = np.zeros(3)
        if loads.distributed_force is not None:
            per_length += loads.distributed_force
        if loads.gravity is not None:
            per_length += weight * np.asarray(loads.gravity)
        np.testing.assert_allclose(got["force_per_length"][:, j], per_length, rtol=0, atol=ROUND_OFF * scale)
        for s in samples:
            n = got["force_at_end"][:, j] + got["force_per_length"][:, j] * (end - s)
            np.testing.assert_allclose(n, internal_force(robot, actuation, loads, s), rtol=0, atol=ROUND_OFF * scale,
                                       err_msg=f"n(s = {s}) on segment {j} [{start}, {end}]")
    return got


ALL_LOADS = cc.Loads(
    tip_forces={0: (0.01, -0.1, 0.05), 1: (0.0, 0.1, 0.0), 2: (-0.2, 0.03, 0.0)},
    tip_moment=(0.001, 0.0, 0.0),
    distributed_force=(0.0, 0.3, -0.1),
    gravity=cc.DEFAULT_GRAVITY,
)


def random_actuation(robot, rng):
    """Random alpha and a valid beta with the outer tip 20-90 mm out."""
    lengths = np.array([t.length for t in robot.tubes])
    tips = [rng.uniform(0.02, 0.09)]
    for k in range(robot.n_tubes - 2, -1, -1):
        tips.insert(0, tips[0] + rng.uniform(0.0, lengths[k] - lengths[k + 1]))
    return cc.Actuation(tuple(rng.uniform(-np.pi, np.pi, robot.n_tubes)), tuple(lengths - np.array(tips)))


@pytest.mark.parametrize("seed", range(6))
def test_random_configurations_of_table2(table2, seed):
    rng = np.random.default_rng(seed)
    actuation = random_actuation(table2, rng)
    exposed = actuation.tip_arc_lengths(table2)[0]
    loads = cc.Loads(
        tip_forces=ALL_LOADS.tip_forces, tip_moment=ALL_LOADS.tip_moment,
        point_forces=[(rng.uniform(0, exposed), tuple(rng.normal(size=3))) for _ in range(2)],
        distributed_force=ALL_LOADS.distributed_force, gravity=ALL_LOADS.gravity,
    )
    loads.validate_for(table2, actuation)
    check_layout(table2, actuation, loads)


def test_curvature_starting_inside_the_actuation_unit_is_clipped_at_the_base(table5):
    # beta_0 = 0.195 > Ls_0 = 0.165: tube 0 is curved from s = 0 on (tips at 0.095 and 0.055 m)
    actuation = cc.Actuation((0.0, 0.0), (0.195, 0.115))
    loads = cc.Loads(tip_forces={0: (0.0, 0.05, 0.0), 1: (0.02, 0.0, 0.0)}, point_forces=[(0.05, (0.0, 0.0, -0.1))],
                     distributed_force=(0.1, 0.0, 0.0), gravity=cc.DEFAULT_GRAVITY)
    got = check_layout(table5, actuation, loads, slots=1)
    assert got["points"][0] == 0.0
    assert np.all(got["curved"][0, :] == 1)


# --- coincident points -------------------------------------------------------------------
def dyadic_robot():
    """Three tubes whose lengths are exact binary fractions, so that coinciding points coincide
    to the bit: L = 0.25, 0.125, 0.09375 m."""
    tube = lambda inner, outer, ls, lc: cc.Tube(inner, outer, ls, lc, 5.0, 70e9, 26e9)
    return cc.Robot((tube(0.4e-3, 0.5e-3, 0.125, 0.125), tube(0.6e-3, 0.75e-3, 0.0625, 0.0625),
                     tube(0.8e-3, 0.9e-3, 0.0625, 0.03125)))


#: beta = (0.125, 0, 0): tips 0.125, 0.125, 0.09375 (tubes 0 and 1 end together); curvature
#: starts 0, 0.0625, 0.0625 (tube 0 curved from the base; tubes 1 and 2 curve from one point).
COINCIDENT = cc.Actuation((0.0, 1.0, -2.0), (0.125, 0.0, 0.0))


def test_coincident_points_make_zero_length_segments():
    robot = dyadic_robot()
    tips = COINCIDENT.tip_arc_lengths(robot)
    # a point force exactly at tube 2's tip, one slot unused (s = 0)
    loads = cc.Loads(tip_forces=ALL_LOADS.tip_forces, tip_moment=ALL_LOADS.tip_moment,
                     point_forces=[(tips[2], (0.0, 0.0, 0.4))], distributed_force=ALL_LOADS.distributed_force,
                     gravity=ALL_LOADS.gravity)
    loads.validate_for(robot, COINCIDENT)
    got = check_layout(robot, COINCIDENT, loads)
    lengths = got["end"] - got["start"]
    # 8 points at 4 distinct arc lengths, so 3 segments of length > 0 and 5 of length 0: from the
    # base to the first point and between the two points at 0 (tube 0's curvature start, the
    # unused slot), at 0.0625 (two curvature starts), at 0.09375 (tube 2's tip and the point
    # force) and at 0.125 (two tips)
    assert np.count_nonzero(lengths == 0.0) == 5
    assert np.all(lengths >= 0.0)
    # the last segment is the zero-length one at the common tip of tubes 0 and 1: both present
    assert lengths[-1] == 0.0 and list(got["present"][:, -1]) == [1, 1, 0]


def test_zero_length_segments_are_harmless_in_a_model():
    """The PCS pieces of a zero-length segment are identities: the unloaded robot with all alpha
    equal is still the closed-form chain of arcs."""
    robot = dyadic_robot()
    actuation = cc.Actuation((0.7,) * 3, COINCIDENT.beta)
    solution = cc.PCSModel(robot, pieces_per_section=3).solve(actuation)
    expected = circular_arc_chain(robot, actuation)
    assert solution.converged
    np.testing.assert_allclose(solution.tip_position, expected["tip_position"], rtol=0, atol=EXACT_ARC)


# --- forces beyond a segment -------------------------------------------------------------
def layout_force(robot, actuation, loads, s_values, slots=2) -> np.ndarray:
    """n(s) of the layout, force_at_end + force_per_length (end - s) on the segment of length > 0
    that holds s (3 x len(s_values)): two layouts cut at other points compare this way."""
    got = evaluate(robot, actuation, loads, slots)
    columns = []
    for s in s_values:
        (j,) = [j for j, (a, b) in enumerate(zip(got["start"], got["end"])) if a < s < b]
        columns.append(got["force_at_end"][:, j] + got["force_per_length"][:, j] * (got["end"][j] - s))
    return np.column_stack(columns)


def between_points(robot, actuation, count=40):
    """Arc lengths on the exposed robot that are no transition point."""
    return (np.arange(count) + 0.37) / count * actuation.tip_arc_lengths(robot)[0]


def test_a_point_force_at_the_base_bends_nothing(table2, demo_actuation):
    """A force at s = 0 acts on the base plate: no segment carries it (also the unused slots)."""
    with_base_force = cc.Loads(tip_forces=ALL_LOADS.tip_forces, point_forces=[(0.0, (3.0, -2.0, 1.0))])
    without = cc.Loads(tip_forces=ALL_LOADS.tip_forces)
    check_layout(table2, demo_actuation, with_base_force)
    s = between_points(table2, demo_actuation)
    np.testing.assert_array_equal(layout_force(table2, demo_actuation, with_base_force, s),
                                  layout_force(table2, demo_actuation, without, s))


def test_a_point_force_at_the_robot_tip_is_a_tip_force(table2, demo_actuation):
    tip = demo_actuation.tip_arc_lengths(table2)[0]
    as_point = cc.Loads(point_forces=[(tip, (0.1, 0.2, -0.3))])
    as_tip_force = cc.Loads(tip_forces={0: (0.1, 0.2, -0.3)})
    check_layout(table2, demo_actuation, as_point)
    s = between_points(table2, demo_actuation)
    np.testing.assert_array_equal(layout_force(table2, demo_actuation, as_point, s),
                                  layout_force(table2, demo_actuation, as_tip_force, s))


def test_a_point_force_between_the_outer_tips_loads_only_what_lies_before_it(table2, demo_actuation):
    tips = demo_actuation.tip_arc_lengths(table2)  # 0.145, 0.085, 0.075
    s = 0.5 * (tips[1] + tips[2])
    got = check_layout(table2, demo_actuation, cc.Loads(point_forces=[(s, (0.0, 1.0, 0.0))]))
    before = 0.5 * (got["start"] + got["end"]) < s
    assert before.any() and (~before).any()
    np.testing.assert_array_equal(got["force_at_end"][:, before], np.array([[0.0], [1.0], [0.0]]) * np.ones(before.sum()))
    np.testing.assert_array_equal(got["force_at_end"][:, ~before], 0.0)


def test_a_point_force_beyond_the_last_tip_is_carried_by_every_segment(table2, demo_actuation):
    """Outside what Loads.validate_for accepts, but a legal graph input: the force lies beyond
    every tube, so every segment of the robot carries it, and the stretch past the robot tip has
    no tube on it (and so no self-weight)."""
    tip = demo_actuation.tip_arc_lengths(table2)[0]
    loads = cc.Loads(tip_forces=ALL_LOADS.tip_forces, point_forces=[(tip + 0.01, (0.0, 0.0, 0.5))],
                     gravity=cc.DEFAULT_GRAVITY)
    with pytest.raises(ValueError, match="outside the exposed robot"):
        loads.validate_for(table2, demo_actuation)
    got = check_layout(table2, demo_actuation, loads)
    assert got["end"][-1] == pytest.approx(tip + 0.01, abs=ROUND_OFF)
    np.testing.assert_array_equal(got["present"][:, -1], 0)
    np.testing.assert_array_equal(got["force_per_length"][:, -1], 0.0)
    assert np.all(got["force_at_end"][2, :] >= 0.5 - ROUND_OFF)


def test_distributed_load_and_gravity_are_summed_over_the_segments_beyond(table2, demo_actuation):
    loads = cc.Loads(distributed_force=(0.0, 0.3, -0.1), gravity=cc.DEFAULT_GRAVITY)
    got = check_layout(table2, demo_actuation, loads)
    # the internal force at the base is the whole distributed load and the robot's whole weight
    tips = demo_actuation.tip_arc_lengths(table2)
    total = np.array([0.0, 0.3, -0.1]) * tips[0] + np.array(cc.DEFAULT_GRAVITY) * sum(
        t.area * t.density * tip for t, tip in zip(table2.tubes, tips))
    base = got["force_at_end"][:, 0] + got["force_per_length"][:, 0] * (got["end"][0] - got["start"][0])
    np.testing.assert_allclose(base, total, rtol=1e-14, atol=0)
    # nothing lies beyond the robot tip
    np.testing.assert_array_equal(got["force_at_end"][:, -1], 0.0)
