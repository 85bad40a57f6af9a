"""The exact Cosserat model against closed forms, its own convergence order, symmetries and the
global equilibrium of the solved rod."""

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import ctr_casadi as cc

from ..conftest import ROUND_OFF, TIGHT_SOLVER
from ..references import cantilever_tip_deflection, circular_arc_chain, elastica_cantilever_tip

@pytest.fixture(scope="module")
def demo(table2_cosserat, demo_actuation, table3_loads):
    return table2_cosserat.solve(demo_actuation, table3_loads)


def rot_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@pytest.mark.parametrize(
    "alpha, beta",
    [(0.0, (0.12, 0.07, 0.06)), (1.3, (0.15, 0.06, 0.05)), (-2.0, (0.05, 0.05, 0.05)), (0.4, (0.2, 0.1, 0.08))],
)
def test_unloaded_equal_alpha_is_chain_of_arcs(table2_cosserat, table2, alpha, beta):
    actuation = cc.Actuation((alpha,) * 3, beta)
    sol = table2_cosserat.solve(actuation)
    ref = circular_arc_chain(table2, actuation)
    assert sol.converged
    assert np.linalg.norm(sol.tip_position - ref["tip_position"]) < 1e-9
    np.testing.assert_allclose(sol.tip_tangent, ref["tip_tangent"], atol=1e-9)
    assert np.max(np.abs(sol.torsion)) < 1e-12
    np.testing.assert_allclose(sol.twist_angle, alpha, atol=1e-12)


def straight_rod(length=0.1):
    return cc.Robot((cc.Tube(0.0, 0.5e-3, length, 0.0, 0.0, 70e9, 26e9),))


def test_small_tip_force_matches_cantilever():
    robot = straight_rod()
    model = cc.CosseratModel(robot, steps_per_segment=40)
    force = 1e-4
    sol = model.solve(cc.Actuation((0.0,), (0.0,)), cc.Loads(tip_forces={0: (force, 0, 0)}))
    expected = cantilever_tip_deflection(force, 0.1, robot.tubes[0].bending_stiffness)
    assert sol.converged
    assert sol.tip_position[0] == pytest.approx(expected, rel=5e-3)
    assert abs(sol.tip_position[1]) < 1e-15


def test_large_tip_force_matches_elastica():
    """F L^2 / EI = 23: far beyond small deflection. Direct Newton from the zero guess converges
    here to an unstable looped equilibrium; the cold solve must follow the load instead."""
    robot = straight_rod()
    model = cc.CosseratModel(robot, steps_per_segment=40)
    force = 0.5
    sol = model.solve(cc.Actuation((0.0,), (0.0,)), cc.Loads(tip_forces={0: (force, 0, 0)}))
    exact = elastica_cantilever_tip(force, 0.1, robot.tubes[0].bending_stiffness)
    assert sol.converged and sol.residual_norm <= model.settings.tolerance
    assert sol.strategy == "fast-newton+load-continuation"
    assert abs(sol.tip_position[0] - exact["x"]) < 1e-6
    assert abs(sol.tip_position[2] - exact["z"]) < 1e-6


def test_fourth_order_convergence(table2, demo_actuation, table3_loads):
    actuation = demo_actuation
    loads = table3_loads.scaled(0.5)
    tips = []
    for steps in (10, 20, 40, 80):
        sol = cc.CosseratModel(table2, steps_per_segment=steps, settings=TIGHT_SOLVER).solve(actuation, loads)
        assert sol.converged
        tips.append(sol.tip_position)
    differences = [np.linalg.norm(a - b) for a, b in zip(tips[:-1], tips[1:])]
    orders = [math.log2(a / b) for a, b in zip(differences[:-1], differences[1:])]
    assert min(orders) >= 3.5, orders


def test_demo_configuration_converges(demo, table2_cosserat):
    assert demo.converged
    assert demo.residual_norm <= table2_cosserat.settings.tolerance
    # Table 3 forces bend the Table 2 robot far over: the tip tangent turns by more than 60 deg.
    assert demo.tip_tangent[2] < math.cos(math.radians(60))


def loaded_solution(model, actuation, loads):
    sol = model.solve(actuation, loads)
    assert sol.converged
    return sol


def mapped_unknowns(z, linear):
    """Unknowns [m_xy(0)/EI, tau(0)] under a map of the base frame (rotation or mirror about z)."""
    z = np.array(z)
    z[0:2] = linear[0:2, 0:2] @ z[0:2] * (1 if np.linalg.det(linear) > 0 else -1)
    if np.linalg.det(linear) < 0:
        z[2:] = -z[2:]
    return z


@settings(max_examples=4, deadline=None)
@given(angle=st.floats(-math.pi, math.pi))
def test_rotation_symmetry(table2_cosserat, demo, angle, demo_actuation, table3_loads):
    base = demo_actuation
    loads = table3_loads
    R = rot_z(angle)
    rotated_loads = cc.Loads(tip_forces={i: tuple(R @ f) for i, f in loads.tip_forces.items()})
    actuation = cc.Actuation(tuple(a + angle for a in base.alpha), base.beta)
    sol = table2_cosserat.solve(actuation, rotated_loads, guess=mapped_unknowns(demo.unknowns, R))
    assert sol.converged
    np.testing.assert_allclose(sol.tip_position, R @ demo.tip_position, atol=1e-10)
    np.testing.assert_allclose(sol.torsion, demo.torsion, atol=1e-8)
    np.testing.assert_allclose(sol.unknowns, mapped_unknowns(demo.unknowns, R), atol=1e-8)


def test_mirror_symmetry(table2_cosserat, demo, demo_actuation, table3_loads):
    base = demo_actuation
    S = np.diag([1.0, -1.0, 1.0])
    loads = table3_loads
    mirrored = cc.Loads(tip_forces={i: tuple(S @ f) for i, f in loads.tip_forces.items()})
    sol = table2_cosserat.solve(cc.Actuation(tuple(-a for a in base.alpha), base.beta), mirrored)
    assert sol.converged
    np.testing.assert_allclose(sol.unknowns, mapped_unknowns(demo.unknowns, S), atol=1e-8)
    np.testing.assert_allclose(sol.tip_position, S @ demo.tip_position, atol=1e-10)
    np.testing.assert_allclose(sol.torsion, -demo.torsion, atol=1e-8)


def point_on_backbone(sol, s):
    k = int(np.argmin(np.abs(sol.arc_length - s)))
    assert abs(sol.arc_length[k] - s) < 1e-12
    return sol.backbone[k]


def test_global_equilibrium_point_loads(table2):
    model = cc.CosseratModel(table2, steps_per_segment=40, settings=TIGHT_SOLVER)
    actuation = cc.Actuation((0.3, 2.0, -1.0), (0.13, 0.07, 0.05))
    loads = cc.Loads(
        tip_forces={0: (0.02, -0.05, -0.1), 1: (0.0, 0.1, 0.0), 2: (-0.2, 0.0, 0.03)},
        tip_moment=(0.001, -0.002, 0.0005),
        point_forces=[(0.031, (0.05, 0.02, 0.0)), (0.1, (0.0, -0.04, 0.01))],
    )
    sol = model.solve(actuation, loads)
    assert sol.converged
    tips = actuation.tip_arc_lengths(table2)
    moment = np.array(loads.tip_moment)
    for i, force in loads.tip_forces.items():
        moment += np.cross(point_on_backbone(sol, tips[i]), force)
    for s, force in loads.point_forces:
        moment += np.cross(point_on_backbone(sol, s), force)
    q, w, p = model.encode(actuation, loads)
    states = np.asarray(model.graph.call({"z": sol.unknowns, "q": q, "w": w, "p": p})["states"])
    base_moment = states[model.state_layout.moment, 0]
    scale = np.linalg.norm(moment)
    assert np.linalg.norm(base_moment - moment) <= 1e-9 * scale
    # The tip moment is carried at the tip itself (the distal boundary condition).
    np.testing.assert_allclose(states[model.state_layout.moment, -1], loads.tip_moment, atol=1e-12)


def test_distributed_load_and_gravity_balance(table2):
    """Moment balance with distributed loads needs a quadrature of p x f; Simpson's rule on the
    RK4 nodes is exact to O(h^4), so the balance is checked at the quadrature's own accuracy."""
    model = cc.CosseratModel(table2, steps_per_segment=40, settings=TIGHT_SOLVER)
    actuation = cc.Actuation((0.0, 1.0, 2.0), (0.12, 0.07, 0.06))
    loads = cc.Loads(distributed_force=(0.0, 0.3, 0.0), gravity=(0.0, -9.81, 0.0))
    sol = model.solve(actuation, loads)
    assert sol.converged
    q, w, p = model.encode(actuation, loads)
    states = np.asarray(model.graph.call({"z": sol.unknowns, "q": q, "w": w, "p": p})["states"])
    s, pos = states[model.state_layout.arc_length].ravel(), states[model.state_layout.position].T
    tips = actuation.tip_arc_lengths(table2)
    mass = np.array([t.area * t.density for t in table2.tubes])
    moment = np.zeros(3)
    for a in range(0, len(s) - 1):
        b = a + 1
        if s[b] - s[a] <= 0:
            continue
        mid_s = 0.5 * (s[a] + s[b])
        weight = np.sum(mass * (tips > mid_s))
        f = np.array([0.0, 0.3, 0.0]) + weight * np.array([0.0, -9.81, 0.0])
        moment += (s[b] - s[a]) * np.cross(0.5 * (pos[a] + pos[b]), f)  # trapezoid on p
    assert np.linalg.norm(states[model.state_layout.moment, 0] - moment) <= 1e-5 * np.linalg.norm(moment)


def test_non_converging_solve_is_reported(table2, demo, demo_actuation, table3_loads):
    model = cc.CosseratModel(table2, steps_per_segment=10,
                             settings=cc.SolverSettings(max_iter=1, continuation=False))
    sol = model.solve(demo_actuation, table3_loads)
    assert not sol.converged
    assert sol.residual_norm > model.settings.tolerance
    assert sol.strategy == "failed"


def test_bad_guess_and_inputs(table2_cosserat, demo_actuation, table2):
    with pytest.raises(ValueError, match="guess must have length 5"):
        table2_cosserat.solve(demo_actuation, guess=[0.0, 0.0])
    with pytest.raises(ValueError, match="guess must be finite"):
        table2_cosserat.solve(demo_actuation, guess=[0.0, float("nan"), 0, 0, 0])
    for steps in (0, 2.5, 10**8, True):
        with pytest.raises(ValueError, match="steps_per_segment must be an integer"):
            cc.CosseratModel(table2, steps_per_segment=steps)
    with pytest.raises(ValueError, match="point_forces has 3 entries"):
        table2_cosserat.solve(demo_actuation, cc.Loads(point_forces=[(0.01, (0, 0, 0))] * 3))


def test_graph_takes_design_parameters(table2):
    """One graph for every design: a changed precurvature is an input, not a rebuild."""
    model = cc.CosseratModel(table2, steps_per_segment=20)
    actuation = cc.Actuation((0.0,) * 3, (0.12, 0.07, 0.06))
    tubes = list(table2.tubes)
    tubes[0] = cc.Tube(**{**tubes[0].__dict__, "precurvature": 12.0})
    other = cc.Robot(tuple(tubes))
    sol = model.solve(actuation, robot=other)
    ref = circular_arc_chain(other, actuation)
    assert sol.converged
    assert np.linalg.norm(sol.tip_position - ref["tip_position"]) < 1e-8


class _CosseratWithoutSkipping(cc.CosseratModel):
    skip_empty_segments = False


def test_unused_point_force_slots_change_nothing(table2, demo_actuation, table3_loads):
    """Two unused slots are zero-length segments, skipped in the graph: the solution is the one of
    the model without slots, and values and derivatives (in every input) are those of the graph
    that evaluates the skipped RK4 steps."""
    without = cc.CosseratModel(table2, steps_per_segment=8, point_force_slots=0)
    skipping = cc.CosseratModel(table2, steps_per_segment=8)
    evaluating = _CosseratWithoutSkipping(table2, steps_per_segment=8)
    a, b = without.solve(demo_actuation, table3_loads), skipping.solve(demo_actuation, table3_loads)
    assert a.converged and b.converged
    np.testing.assert_allclose(b.unknowns, a.unknowns, rtol=0, atol=ROUND_OFF)
    np.testing.assert_allclose(b.tip_position, a.tip_position, rtol=0, atol=ROUND_OFF)
    np.testing.assert_allclose(b.backbone, a.backbone, rtol=0, atol=ROUND_OFF)
    q, w, p = skipping.encode(demo_actuation, table3_loads)
    checked = []
    for model in (skipping, evaluating):
        f = model.residual_function
        z_, q_, w_, p_ = (ca.MX.sym(f.name_in(k), f.sparsity_in(k)) for k in range(4))
        jacobian = ca.Function("j", [z_, q_, w_, p_], [ca.jacobian(f(z_, q_, w_, p_), ca.vertcat(z_, q_, w_, p_))])
        states = model.graph.call({"z": b.unknowns, "q": q, "w": w, "p": p})["states"]
        checked.append([np.asarray(states), np.asarray(jacobian(b.unknowns, q, w, p))])
    for mine, theirs in zip(*checked):
        assert np.all(np.isfinite(mine))
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=ROUND_OFF * max(1.0, np.abs(theirs).max()))


def test_the_coarse_twin_is_the_same_model_on_a_coarser_grid(table2):
    """The load continuation's coarse twin (``continuation_model``) must take the model's own z, q,
    w and p: the generated solve calls both with the same vectors."""
    from ctr_casadi.models.cosserat import CONTINUATION_STEPS_PER_SEGMENT
    model = cc.CosseratModel(table2, steps_per_segment=12, point_force_slots=1)
    twin = model.continuation_model
    assert twin is model.continuation_model  # built once
    assert twin.steps_per_segment == CONTINUATION_STEPS_PER_SEGMENT and twin.name != model.name
    assert (twin.n_unknowns, twin.load_size, twin.design_size, twin.point_force_slots) == (
        model.n_unknowns, model.load_size, model.design_size, model.point_force_slots)
    assert twin.robot is model.robot
    assert twin.continuation_model is None and not twin.settings.coarse_continuation
    # too few steps to gain from a twin
    assert cc.CosseratModel(table2, steps_per_segment=2 * CONTINUATION_STEPS_PER_SEGMENT).continuation_model is None
