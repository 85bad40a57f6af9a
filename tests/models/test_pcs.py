"""The piecewise-constant-strain model: exact arcs, closed forms, the two formulations, and its
accuracy and convergence order against the Cosserat model on a fixed set of Table 2 cases."""

import math

import casadi as ca
import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.models.pcs import PCSModel
from ctr_casadi.models.physics import arc_piece, sinc_of_square

from ..conftest import EXACT_ARC, SAME_ROOT, is_root
from ..references import circular_arc_chain, constant_strain_arc

PIECES = (5, 10, 20, 40)


def accuracy_configurations(robot, count=24, seed=3):
    """Seeded random alpha in [-pi, pi], valid beta (tips ordered, outer tip 30-90 mm out), and the
    Table 3 tip forces scaled by 0.25, 0.5 and 1 in turn."""
    rng = np.random.default_rng(seed)
    lengths = np.array([t.length for t in robot.tubes])
    forces = cc.presets.table3_loads()
    cases = []
    for k in range(count):
        alpha = rng.uniform(-math.pi, math.pi, 3)
        tip3 = rng.uniform(0.03, 0.09)
        tip2 = tip3 + rng.uniform(0.0, lengths[1] - lengths[2])
        tip1 = tip2 + rng.uniform(0.02, lengths[0] - lengths[1])
        beta = lengths - np.array([tip1, tip2, tip3])
        cases.append((cc.Actuation(tuple(alpha), tuple(beta)), forces.scaled((0.25, 0.5, 1.0)[k % 3])))
    return cases


def shooting_guess_from_cosserat(robot, cosserat_solution):
    """PCS shooting unknowns [m_xy/sum EI, tau, m_z/sum EI] from the Cosserat ones [m_xy/sum EI, tau]
    (the Cosserat base moment about the axis is sum GJ tau(0))."""
    ei = sum(t.bending_stiffness for t in robot.tubes)
    gj = np.array([t.torsional_stiffness for t in robot.tubes])
    z = cosserat_solution.unknowns
    return np.concatenate([z, [gj @ z[2:] / ei]])


@pytest.fixture(scope="module")
def reference_set(table2):
    """Cosserat (80 steps per segment) solutions of the accuracy set, computed once. Each is
    started from a PCS (10 pieces, order 2) solve, which puts Newton on the same equilibrium
    branch quickly; the reference's own residual decides convergence. The set is the first 24
    STABLE references of 25 draws: draw 19 is an unstable equilibrium (det sign -1 in Cosserat and
    PCS, margin 0.1), where a PCS solve of another order may rightly leave for a stable root, so
    no error at one equilibrium can be measured there; the solve reports it BRANCH_CHANGED (the
    direct root from the start has the other det sign, and the load ramp from the unloaded robot
    meets a fold)."""
    cosserat = cc.CosseratModel(table2, steps_per_segment=80)
    starter = PCSModel(table2, pieces_per_section=10, order=2)
    cases = []
    for actuation, loads in accuracy_configurations(table2, count=25):
        start = starter.solve(actuation, loads)
        reference = cosserat.solve(actuation, loads, guess=start.unknowns[: cosserat.n_unknowns])
        if not is_root(reference):
            reference = cosserat.solve(actuation, loads)
        if reference.status not in (cc.SolveStatus.UNSTABLE, cc.SolveStatus.BRANCH_CHANGED):
            cases.append((actuation, loads, reference))
    return cases[:24]


@pytest.fixture(scope="module")
def error_table(table2, reference_set):
    """J_e [% of l_1] of every case for each (order, pieces), warm-started from the reference."""
    table = {}
    for order in (1, 2):
        for pieces in PIECES:
            model = PCSModel(table2, pieces_per_section=pieces, order=order)
            errors = []
            for actuation, loads, reference in reference_set:
                solution = model.solve(actuation, loads, guess=shooting_guess_from_cosserat(table2, reference))
                assert is_root(solution) and solution.stable == reference.stable, (order, pieces, actuation)
                errors.append(100 * solution.tip_error(reference))
            table[order, pieces] = np.array(errors)
    return table


# --- exact pieces ------------------------------------------------------------------------
# The arc coefficients are polynomials valid up to a piece angle of physics.PHI_MAX = 2 rad: the
# last case is at the bound (40 1/m over 50 mm); tests/models/test_pcs_order4.py checks that a
# longer piece (8 rad) is reported by the piece-angle guard.
@pytest.mark.parametrize(
    "u, h", [((0.0, 6.0), 0.01), ((-3.0, 4.0), 0.05), ((1e-7, -2e-7), 0.02), ((0.0, 0.0), 0.03), ((40.0, 0.0), 0.05)]
)
def test_arc_piece_is_the_exponential_of_the_constant_strain(u, h):
    f = _arc_piece_function()
    rotation, displacement = (np.asarray(v) for v in f(ca.DM(u), h))
    ref_rotation, ref_displacement = constant_strain_arc((u[0], u[1], 0.0), h)
    np.testing.assert_allclose(rotation, ref_rotation, rtol=0, atol=1e-14)
    np.testing.assert_allclose(displacement.ravel(), ref_displacement, rtol=0, atol=1e-15)


def _arc_piece_function():
    u, h = ca.SX.sym("u", 2), ca.SX.sym("h")
    rotation, displacement = arc_piece(u, h)
    return ca.Function("arc", [u, h], [rotation, displacement])


def test_straight_piece_jacobian_is_finite_and_exact():
    u, h = ca.SX.sym("u", 2), ca.SX.sym("h")
    rotation, displacement = arc_piece(u, h)
    outputs = ca.vertcat(ca.reshape(rotation, 9, 1), displacement)
    jac = ca.Function("piece_jacobian", [u, h], [ca.jacobian(outputs, ca.vertcat(u, h))])
    hess = ca.Function("piece_hessian", [u, h], [ca.jacobian(ca.jacobian(displacement[0], u), u)])
    value = np.asarray(jac(ca.DM.zeros(2), 0.1))
    assert np.all(np.isfinite(value))
    assert np.all(np.isfinite(np.asarray(hess(ca.DM.zeros(2), 0.1))))
    # At u = 0: d displacement_x / d uy = h^2 / 2, d R[0, 2] / d uy = h (R[0,2] is row 0 col 2).
    assert value[9, 1] == pytest.approx(0.1**2 / 2, abs=1e-15)
    assert value[6, 1] == pytest.approx(0.1, abs=1e-15)  # column-major: entry 6 is R[0, 2]
    assert value[11, 2] == pytest.approx(1.0, abs=1e-15)


def test_sinc_is_exact_and_smooth_near_zero():
    # (Once an if_else between a Taylor branch and sin(x)/x at x^2 = 1e-2; now one polynomial,
    # checked on both sides of that old threshold and at 0, value and derivative.)
    x2 = ca.SX.sym("x2")
    f = ca.Function("f", [x2], [sinc_of_square(x2), ca.gradient(sinc_of_square(x2), x2)])
    for value in (1e-2 * (1 - 1e-12), 1e-2 * (1 + 1e-12)):
        s, ds = (float(v) for v in f(value))
        x = math.sqrt(value)
        assert s == pytest.approx(math.sin(x) / x, abs=3e-16)  # a few ulp of 1
        assert ds == pytest.approx((x * math.cos(x) - math.sin(x)) / (2 * x**3), abs=1e-13)
    s0, ds0 = (float(v) for v in f(0.0))
    assert (s0, ds0) == (1.0, pytest.approx(-1 / 6, abs=1e-16))


@pytest.mark.parametrize("order", (2, 4))
def test_graph_jacobian_is_finite_where_pieces_are_straight(table2, order):
    model = PCSModel(table2, pieces_per_section=5, order=order)
    q, w, p = model.encode(cc.Actuation((0.2, 0.2, 0.2), (0.12, 0.07, 0.06)))
    jac = np.asarray(model.shooting_jacobian_function(np.zeros(model.n_unknowns), q, w, p))
    assert np.all(np.isfinite(jac))
    straight = cc.Robot(tuple(cc.Tube(t.inner_diameter, t.outer_diameter, t.straight_length, t.curved_length, 0.0,
                                      t.youngs_modulus, t.shear_modulus) for t in table2.tubes))
    jac = np.asarray(model.shooting_jacobian_function(np.zeros(model.n_unknowns), q, w, straight.design_vector()))
    assert np.all(np.isfinite(jac)) and np.linalg.matrix_rank(jac) == model.n_unknowns


# --- closed forms ------------------------------------------------------------------------
@pytest.mark.parametrize("order", (1, 2, 4))
@pytest.mark.parametrize("formulation", ("shooting", "paper"))
@pytest.mark.parametrize(
    "alpha, beta", [(0.0, (0.12, 0.07, 0.06)), (1.3, (0.15, 0.06, 0.05)), (-2.0, (0.05, 0.05, 0.05))]
)
def test_unloaded_equal_alpha_is_the_closed_form_arc_chain(table2, order, formulation, alpha, beta):
    actuation = cc.Actuation((alpha,) * 3, beta)
    model = _model(table2, 5, order, formulation)
    solution = model.solve(actuation)
    expected = circular_arc_chain(table2, actuation)
    assert solution.converged
    np.testing.assert_allclose(solution.tip_position, expected["tip_position"], rtol=0, atol=EXACT_ARC)
    np.testing.assert_allclose(solution.tip_tangent, expected["tip_tangent"], rtol=0, atol=EXACT_ARC)
    np.testing.assert_allclose(solution.torsion, 0.0, atol=1e-12)


_MODELS = {}


def _model(robot, pieces, order, formulation="shooting"):
    key = (pieces, order, formulation)
    if key not in _MODELS:
        _MODELS[key] = PCSModel(robot, pieces_per_section=pieces, order=order, formulation=formulation)
    return _MODELS[key]


# --- two formulations, one answer --------------------------------------------------------
MIXED_LOADS = cc.Loads(
    tip_forces={0: (0.0, 0.0, -0.05), 1: (0.0, 0.03, 0.0)},
    tip_moment=(0.001, -0.002, 0.003),
    point_forces=[(0.05, (0.02, 0.0, 0.01))],
    distributed_force=(0.0, 0.2, 0.1),
    gravity=cc.DEFAULT_GRAVITY,
)


@pytest.mark.parametrize("order", (1, 2))
@pytest.mark.parametrize(
    "actuation, loads",
    [
        (cc.presets.demo_actuation(), cc.presets.table3_loads().scaled(0.5)),
        (cc.Actuation((0.0, 1.0, -2.0), (0.12, 0.07, 0.06)), MIXED_LOADS),
    ],
)
def test_shooting_and_paper_formulations_give_the_same_shape(table2, order, actuation, loads):
    shooting = _model(table2, 5, order).solve(actuation, loads)
    paper = _model(table2, 5, order, "paper").solve(actuation, loads)
    assert shooting.converged and paper.converged
    np.testing.assert_allclose(paper.backbone, shooting.backbone, rtol=0, atol=SAME_ROOT)
    np.testing.assert_allclose(paper.frames, shooting.frames, rtol=0, atol=SAME_ROOT)
    np.testing.assert_allclose(paper.torsion, shooting.torsion, rtol=0, atol=1e-7)
    # The paper's fixed point holds: the fed-back corners are the computed ones.
    corners = paper.unknowns[3:].reshape(-1, 3)
    np.testing.assert_allclose(corners, paper.extras["corner_positions"].T, rtol=0, atol=SAME_ROOT)


def test_paper_formulation_starts_from_the_pcc_corners(table2, demo_actuation, table3_loads):
    model = _model(table2, 5, 2, "paper")
    actuation = demo_actuation
    q, w, p = model.encode(actuation, table3_loads)
    guess = model.default_guess(q, w, p)
    pcc = cc.PCCModel(table2, pieces_per_section=5).solve(actuation)
    np.testing.assert_array_equal(guess[:3], 0.0)
    np.testing.assert_allclose(guess[3:].reshape(-1, 3), pcc.extras["corner_positions"].T, rtol=0, atol=1e-15)


# --- accuracy against Cosserat -----------------------------------------------------------
# The tests of the accuracy set share ~17 CPU s of fixtures (24 Cosserat references at 80 steps
# per segment, 8 PCS models over them): whichever runs first pays, so all are slow.
@pytest.mark.slow
def test_reference_set_converged(reference_set):
    assert len(reference_set) >= 20
    assert all(reference.converged for _, _, reference in reference_set)


@pytest.mark.slow
def test_accuracy_table_and_observed_orders(error_table):
    print(f"\nJ_e [% of l_1] vs Cosserat (80 steps/segment), {len(error_table[1, 5])} Table-2 cases")
    print("order pieces   mean      max    order(mean)")
    for order in (1, 2):
        for k, pieces in enumerate(PIECES):
            errors = error_table[order, pieces]
            rate = "" if k == 0 else "%.2f" % math.log2(error_table[order, PIECES[k - 1]].mean() / errors.mean())
            print(f"{order:5d} {pieces:6d} {errors.mean():8.4f} {errors.max():8.4f}   {rate}")
    for order in (1, 2):
        for coarse, fine in zip(PIECES[:-1], PIECES[1:]):
            observed = math.log2(error_table[order, coarse].mean() / error_table[order, fine].mean())
            assert abs(observed - order) < 0.2, (order, coarse, observed)


@pytest.mark.slow
def test_accuracy_targets(error_table):
    assert error_table[2, 5].mean() <= 0.5
    assert error_table[2, 5].max() <= 1.5
    assert error_table[2, 10].mean() <= 0.15
    assert 1.0 <= error_table[1, 5].mean() <= 8.0


@pytest.mark.slow
def test_default_solve_finds_the_same_equilibrium_as_the_warm_start(table2, reference_set):
    model = _model(table2, 10, 2)
    for actuation, loads, reference in reference_set[:4]:
        cold = model.solve(actuation, loads)
        warm = model.solve(actuation, loads, guess=shooting_guess_from_cosserat(table2, reference))
        assert cold.converged and warm.converged
        np.testing.assert_allclose(cold.tip_position, warm.tip_position, rtol=0, atol=SAME_ROOT)


# Every kind of load but an axial tip force: with MIXED_LOADS' compressive 0.05 N on tube 1 the
# order-1 scheme is still pre-asymptotic at 40 pieces (J_e 34, 26, 16, 6.4, 2.7 % for 5..80 pieces).
SPREAD_LOADS = cc.Loads(
    tip_forces={1: (0.0, 0.03, 0.0)},
    tip_moment=(0.001, -0.002, 0.003),
    point_forces=[(0.05, (0.02, 0.0, 0.01))],
    distributed_force=(0.0, 0.2, 0.1),
    gravity=cc.DEFAULT_GRAVITY,
)


@pytest.mark.parametrize("order", (1, 2))
def test_distributed_and_point_loads_converge_at_the_order(table2, order):
    cosserat = cc.CosseratModel(table2, steps_per_segment=80)
    actuation = cc.Actuation((0.0, 1.0, -2.0), (0.12, 0.07, 0.06))
    start = _model(table2, 10, 2).solve(actuation, SPREAD_LOADS)
    reference = cosserat.solve(actuation, SPREAD_LOADS, guess=start.unknowns[:5])
    assert reference.converged
    errors = [
        _model(table2, pieces, order).solve(actuation, SPREAD_LOADS).tip_error(reference) for pieces in (10, 20, 40)
    ]
    for coarse, fine in zip(errors[:-1], errors[1:]):
        assert abs(math.log2(coarse / fine) - order) < 0.25, errors


# --- one graph -----------------------------------------------------------------------------
def test_one_compact_graph_of_z_q_w_p(table2):
    small, large = _model(table2, 5, 2), _model(table2, 40, 2)
    assert small.graph.name_in() == ["z", "q", "w", "p"]
    assert small.n_unknowns == 3 + 3
    # The pieces are a mapaccum of one SX piece: the graph does not grow with the piece count.
    assert small.graph.n_instructions() == large.graph.n_instructions()
    assert large.graph.size2_out("states") == 1 + large.n_segments * 40


def test_design_vector_is_an_input(table2, demo_actuation, table3_loads):
    other = cc.Robot(tuple(cc.Tube(t.inner_diameter, t.outer_diameter, t.straight_length, t.curved_length,
                                   0.8 * t.precurvature, t.youngs_modulus, t.shear_modulus) for t in table2.tubes))
    actuation, loads = demo_actuation, table3_loads.scaled(0.25)
    via_input = _model(table2, 5, 2).solve(actuation, loads, robot=other)
    rebuilt = PCSModel(other, pieces_per_section=5, order=2).solve(actuation, loads)
    assert via_input.converged and rebuilt.converged
    np.testing.assert_allclose(via_input.tip_position, rebuilt.tip_position, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"pieces_per_section": 0}, "pieces_per_section"),
        ({"pieces_per_section": 2.5}, "pieces_per_section"),
        ({"order": 3}, "order"),
        ({"formulation": "fourier"}, "formulation"),
        ({"solver": "bisection"}, "solver"),
        ({"solver": "lyapunov"}, "formulation"),
    ],
)
def test_bad_settings_are_value_errors(table2, kwargs, field):
    with pytest.raises(ValueError, match=field):
        PCSModel(table2, **kwargs)
