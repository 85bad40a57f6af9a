"""PCS order 4 and what came with it: its observed order and accuracy against Cosserat, the lean
arc polynomials and exponentials, zero-length pieces and segments, and the piece-angle guard."""

import math
from collections import Counter
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.models.base import PIECE_ANGLE_OUTPUT
from ctr_casadi.models.pcc import PCCModel
from ctr_casadi.models.pcs import PCSModel
from ctr_casadi.models.physics import (PHI_MAX, cosc_of_square, rotation_exp, se3_exp, sinc3_of_square,
                                       sinc_of_square)

from ..conftest import ROUND_OFF, SAME_ROOT, is_root
from ..references import matrix_exponential, skew, transition_points, tubes_at
from .test_pcs import SPREAD_LOADS, accuracy_configurations, reference_set, shooting_guess_from_cosserat  # noqa: F401

_MODELS = {}


def _model(robot, pieces, order=4, **kwargs):
    key = (pieces, order, tuple(sorted(kwargs.items())))
    if key not in _MODELS:
        _MODELS[key] = PCSModel(robot, pieces_per_section=pieces, order=order, **kwargs)
    return _MODELS[key]


def _observed(coarse_errors, fine_errors, ratio=2):
    return math.log(np.mean(coarse_errors) / np.mean(fine_errors), ratio)


# --- order and accuracy ------------------------------------------------------------------
def test_observed_order_on_a_small_loaded_set(table2):
    """Three Table 2 cases (Table 3 tip forces x 0.25, 0.5, 1) and one with every kind of load
    (distributed force, gravity, point force, tip force and moment), against Cosserat with 80 RK4
    steps per segment (its error, ~1e-7 % J_e, is far below order 4's at 10 pieces, ~1e-4 %)."""
    cosserat = cc.CosseratModel(table2, steps_per_segment=80)
    cases = accuracy_configurations(table2, count=3, seed=11)
    cases.append((cc.Actuation((0.0, 1.0, -2.0), (0.12, 0.07, 0.06)), SPREAD_LOADS))
    errors = {5: [], 10: []}
    for actuation, loads in cases:
        start = _model(table2, 10, order=2).solve(actuation, loads)
        reference = cosserat.solve(actuation, loads, guess=start.unknowns[: cosserat.n_unknowns])
        assert reference.converged
        for pieces in errors:
            solution = _model(table2, pieces).solve(actuation, loads, guess=start.unknowns)
            assert solution.converged
            errors[pieces].append(solution.tip_error(reference))
    assert _observed(errors[5], errors[10]) >= 3.8, errors
    assert max(errors[5]) <= 5e-5  # J_e <= 0.005 %


@pytest.fixture(scope="module")
def order4_errors(table2, reference_set):  # noqa: F811 (the accuracy set of test_pcs.py)
    """J_e [% of l_1] of order 4 on the 24 cases for 5, 10 and 20 pieces per section."""
    table = {}
    for pieces in (5, 10, 20):
        model = _model(table2, pieces)
        errors = []
        for actuation, loads, reference in reference_set:
            solution = model.solve(actuation, loads, guess=shooting_guess_from_cosserat(table2, reference))
            assert is_root(solution) and solution.stable == reference.stable, (pieces, actuation)
            errors.append(100 * solution.tip_error(reference))
        table[pieces] = np.array(errors)
    return table


@pytest.mark.slow
def test_order4_five_pieces_within_five_thousandths_of_a_percent(order4_errors):
    print("\norder 4: J_e [% of l_1] vs Cosserat (80 steps/segment), 24 Table-2 cases")
    for pieces, errors in order4_errors.items():
        print(f"  {pieces:3d} pieces: mean {errors.mean():.3g}  max {errors.max():.3g}")
    assert order4_errors[5].max() <= 0.005
    assert order4_errors[5].mean() <= 0.002


@pytest.mark.slow
def test_order4_observed_order_on_the_accuracy_set(order4_errors):
    for coarse, fine in ((5, 10), (10, 20)):
        observed = _observed(order4_errors[coarse], order4_errors[fine])
        assert 3.8 <= observed <= 4.3, (coarse, observed)


# --- the paper formulation at order 4 ------------------------------------------------------
def test_paper_formulation_is_the_shooting_chain_with_point_loads(table2, demo_actuation, table3_loads):
    loads = table3_loads.scaled(0.5)
    shooting = _model(table2, 5).solve(demo_actuation, loads)
    paper = _model(table2, 5, formulation="paper").solve(demo_actuation, loads)
    assert shooting.converged and paper.converged
    np.testing.assert_allclose(paper.backbone, shooting.backbone, rtol=0, atol=SAME_ROOT)
    np.testing.assert_allclose(paper.frames, shooting.frames, rtol=0, atol=SAME_ROOT)


def test_paper_formulation_is_second_order_in_distributed_loads(table2):
    """Lumped corner forces (eq. 38) give the fed-back moment a constant load per piece: the
    formulations differ at O(h^2) with a distributed load (documented in pcs.py)."""
    actuation = cc.Actuation((0.0, 1.0, -2.0), (0.12, 0.07, 0.06))
    loads = cc.Loads(distributed_force=(0.0, 0.2, 0.1), gravity=cc.DEFAULT_GRAVITY)
    gaps = []
    for pieces in (3, 6):  # no point-force slots: the paper's unknowns are 3 per corner
        shooting = _model(table2, pieces, point_force_slots=0).solve(actuation, loads)
        paper = _model(table2, pieces, formulation="paper", point_force_slots=0).solve(actuation, loads)
        assert shooting.converged and paper.converged
        gaps.append(np.linalg.norm(paper.tip_position - shooting.tip_position))
    assert gaps[0] > 1e-7 and abs(math.log2(gaps[0] / gaps[1]) - 2) < 0.3, gaps


# --- lean polynomials and exponentials ---------------------------------------------------
def _series(x, offset):
    """sum_k (-1)^k x^k / (2k + offset)!, exact in rationals (x a float), rounded once: sin(phi)/phi
    (offset 1), (1 - cos phi)/phi^2 (2) and (phi - sin phi)/phi^3 (3) at x = phi^2."""
    x = Fraction(x)
    return float(sum(Fraction((-1) ** k, math.factorial(2 * k + offset)) * x**k for k in range(30)))


@pytest.mark.parametrize("function, offset", [(sinc_of_square, 1), (cosc_of_square, 2), (sinc3_of_square, 3)])
def test_arc_polynomials_are_exact_up_to_the_bound(function, offset):
    phis = np.concatenate([np.linspace(0.0, PHI_MAX, 401), [1e-8, 1e-4, 0.1]])
    worst = max(abs(function(phi**2) / _series(phi**2, offset) - 1) for phi in phis)
    assert worst <= 4e-16  # two units in the last place
    # and against the closed forms where those have no cancellation
    for phi in np.linspace(0.5, PHI_MAX, 7):
        exact = {1: math.sin(phi) / phi, 2: (1 - math.cos(phi)) / phi**2, 3: (phi - math.sin(phi)) / phi**3}[offset]
        assert function(phi**2) == pytest.approx(exact, rel=1e-14)
    # value and first derivative at 0 are the Taylor coefficients themselves
    x2 = ca.SX.sym("x2")
    derivative = ca.Function("d", [x2], [ca.gradient(function(x2), x2)])
    assert function(0.0) == 1 / math.factorial(offset)
    assert float(derivative(0.0)) == pytest.approx(-1 / math.factorial(offset + 2), rel=1e-15)


def test_rotation_and_twist_exponentials_are_the_matrix_exponential():
    rng = np.random.default_rng(4)
    omega_s, nu_s = ca.SX.sym("omega", 3), ca.SX.sym("nu", 3)
    rotation, _ = rotation_exp(omega_s)
    R, d, phi2 = se3_exp(omega_s, nu_s)
    f = ca.Function("exp", [omega_s, nu_s], [rotation, R, d, phi2])
    for _ in range(50):
        omega = rng.normal(size=3)
        omega *= rng.uniform(0, PHI_MAX) / np.linalg.norm(omega)
        nu = rng.normal(size=3) * 0.05
        twist = np.zeros((4, 4))
        twist[:3, :3], twist[:3, 3] = skew(omega), nu
        g = matrix_exponential(twist)
        rot, R_se3, disp, angle2 = (np.asarray(v) for v in f(omega, nu))
        np.testing.assert_allclose(rot, g[:3, :3], rtol=0, atol=1e-14)
        np.testing.assert_allclose(R_se3, g[:3, :3], rtol=0, atol=1e-14)
        np.testing.assert_allclose(disp.ravel(), g[:3, 3], rtol=0, atol=1e-15)
        assert angle2.item() == pytest.approx(omega @ omega, rel=1e-15)


# --- zero-length pieces and segments -----------------------------------------------------
def _random_piece_inputs(rng, piece, robot, h):
    ei = np.array([t.bending_stiffness for t in robot.tubes])
    gj = np.array([t.torsional_stiffness for t in robot.tubes])
    R0 = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    y = np.concatenate([[0.1], rng.normal(size=3) * 0.05, R0.ravel(order="F"), rng.normal(size=3) * 1e-3,
                        rng.uniform(-3, 3, 3), rng.normal(size=3) * 3])
    c = np.concatenate([ei, rng.uniform(0, 7, 3), ei / gj, np.ones(3)])
    c = np.concatenate([c, rng.normal(size=piece.size1_in(1) - c.size)])  # order 4: + f
    extra = [rng.normal(size=3) * 1e-3] if piece.n_in() > 4 else []
    return [y, c, h, rng.normal(size=3) * 0.1] + extra


@pytest.mark.parametrize("order", (1, 2, 4))
@pytest.mark.parametrize("formulation", ("shooting", "paper"))
def test_zero_length_piece_leaves_the_state_unchanged(table2, order, formulation):
    model = _model(table2, 2, order, formulation=formulation)
    piece = model._piece_function(formulation == "paper")
    states = model.state_layout
    # the paper formulation recomputes the moment from the fed-back corners (eq. 6): not carried
    kept = np.ones(states.size, dtype=bool)
    if formulation == "paper":
        kept[states.moment] = False
    rng = np.random.default_rng(order)
    for _ in range(20):
        inputs = _random_piece_inputs(rng, piece, table2, 0.0)
        y_next, phi2 = (np.asarray(v).ravel() for v in piece(*inputs))
        np.testing.assert_array_equal(y_next[kept], inputs[0][kept])
        assert phi2 == 0.0


@pytest.mark.parametrize("order, formulation", [(1, "shooting"), (2, "shooting"), (4, "shooting"), (4, "paper")])
def test_unused_point_force_slots_change_nothing(table2, demo_actuation, table3_loads, order, formulation):
    """Two unused slots (zero-length segments, skipped in the graph) give the solution, and the
    shooting Jacobian, of the model without slots."""
    pieces = 3 if formulation == "paper" else 5  # the paper's unknowns grow with the corners
    without = _model(table2, pieces, order, formulation=formulation, point_force_slots=0)
    default = _model(table2, pieces, order, formulation=formulation)
    a, b = without.solve(demo_actuation, table3_loads), default.solve(demo_actuation, table3_loads)
    assert a.converged and b.converged
    np.testing.assert_allclose(b.tip_position, a.tip_position, rtol=0, atol=ROUND_OFF)
    np.testing.assert_allclose(b.tip_rotation, a.tip_rotation, rtol=0, atol=ROUND_OFF)
    np.testing.assert_allclose(b.backbone, a.backbone, rtol=0, atol=ROUND_OFF)
    if formulation == "shooting":
        np.testing.assert_allclose(b.unknowns, a.unknowns, rtol=0, atol=ROUND_OFF)
        jacobians = [np.asarray(m.shooting_jacobian_function(s.unknowns, *m.encode(demo_actuation, table3_loads)))
                     for m, s in ((without, a), (default, b))]
        assert np.all(np.isfinite(jacobians[1]))
        np.testing.assert_allclose(jacobians[1], jacobians[0], rtol=0, atol=ROUND_OFF * np.abs(jacobians[0]).max())


class _PCSWithoutSkipping(PCSModel):
    skip_empty_segments = False


def test_skipping_empty_segments_keeps_values_and_derivatives(table2, demo_actuation, table3_loads):
    """The switch on the segment length returns what the zero-length pieces computed, and its
    derivatives (Newton's Jacobian, the residual's Jacobian in every input) are theirs."""
    skipping = _model(table2, 5)
    evaluating = _PCSWithoutSkipping(table2, pieces_per_section=5, order=4)
    solution = skipping.solve(demo_actuation, table3_loads)
    q, w, p = skipping.encode(demo_actuation, table3_loads)
    checked = []
    for model in (skipping, evaluating):
        out = model.graph.call({"z": solution.unknowns, "q": q, "w": w, "p": p})
        f = model.residual_function
        z_, q_, w_, p_ = (ca.MX.sym(f.name_in(k), f.sparsity_in(k)) for k in range(4))
        every_input = ca.vertcat(z_, q_, w_, p_)
        jacobian = ca.Function("j", [z_, q_, w_, p_], [ca.jacobian(f(z_, q_, w_, p_), every_input)])
        checked.append([np.asarray(out["states"]), np.asarray(out["residual"]),
                        np.asarray(jacobian(solution.unknowns, q, w, p))])
    for mine, theirs in zip(*checked):
        assert np.all(np.isfinite(mine))
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=ROUND_OFF * max(1.0, np.abs(theirs).max()))


# --- the piece-angle guard ---------------------------------------------------------------
def _strongly_curved(robot, precurvature):
    """The robot with its innermost tube's precurvature replaced."""
    tubes = list(robot.tubes)
    tubes[0] = cc.Tube(**{**tubes[0].__dict__, "precurvature": precurvature})
    return cc.Robot(tuple(tubes))


def test_piece_angle_guard_flags_a_piece_over_the_bound(table2):
    """40 1/m on the innermost tube, whose curved part alone is ~0.1 m out (about 4 rad): one
    piece per section is over PHI_MAX and is reported, four are not; nothing is clamped."""
    robot = _strongly_curved(table2, 40.0)
    actuation = cc.Actuation((0.0,) * 3, (0.12, 0.07, 0.06))
    angles = {}
    for pieces in (1, 4):
        model = PCSModel(robot, pieces_per_section=pieces, order=4)
        solution = model.solve(actuation)
        ratio, ok = (float(v) for v in model.piece_angle_function(solution.unknowns, *model.encode(actuation)))
        assert ratio == pytest.approx(solution.extras["max_piece_angle"] / PHI_MAX, rel=1e-15)
        assert ok == float(ratio <= 1)
        angles[pieces] = solution.extras["max_piece_angle"]
    assert angles[1] > PHI_MAX >= angles[4]
    assert angles[1] == pytest.approx(4 * angles[4], rel=1e-12)  # unloaded, equal alpha: arcs


def test_piece_angle_is_the_largest_arc_angle_of_the_chain(table2, demo_actuation):
    """PCC (rigid tubes, no load): every piece is an arc of the section's weighted curvature, so
    the largest piece angle is max |u| l / N over the sections (tests/references.py)."""
    pieces = 3
    model = PCCModel(table2, pieces_per_section=pieces)
    solution = model.solve(demo_actuation)
    ei = np.array([t.bending_stiffness for t in table2.tubes])
    alpha = np.asarray(demo_actuation.alpha)
    points = transition_points(table2, demo_actuation)
    expected = 0.0
    for a, b in zip(points[:-1], points[1:]):
        present, curved = tubes_at(table2, demo_actuation, 0.5 * (a + b))
        kappa = np.array([t.precurvature for t in table2.tubes]) * curved * present
        u = np.array([np.sum(ei * kappa * -np.sin(alpha)), np.sum(ei * kappa * np.cos(alpha))]) / np.sum(ei * present)
        expected = max(expected, np.linalg.norm(u) * (b - a) / pieces)
    assert solution.extras["max_piece_angle"] == pytest.approx(expected, rel=1e-12)
    assert PIECE_ANGLE_OUTPUT in solution.extras
    with pytest.raises(ValueError, match="no pieces"):
        cc.CosseratModel(table2, steps_per_segment=2).piece_angle_function


def _operations(function):
    names = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}
    return Counter(names.get(function.instruction_id(k)) for k in range(function.n_instructions()))


@pytest.mark.parametrize("order", (1, 2, 4))
def test_pieces_have_no_branch_and_no_sqrt(table2, order):
    """The lean arcs: no if_else and no sqrt in any piece, and sin and cos only of the tubes'
    angles, once per tube and strain evaluation (orders 1 and 4 once, order 2 twice)."""
    operations = _operations(_model(table2, 2, order)._piece_function(False))
    assert operations["if_else_zero"] == 0 and operations["sqrt"] == 0
    assert operations["sin"] == operations["cos"] == table2.n_tubes * (2 if order == 2 else 1)


def test_pcc_piece_has_no_branch_and_no_sqrt(table2):
    operations = _operations(PCCModel(table2, pieces_per_section=2)._piece_function())
    assert operations["if_else_zero"] == 0 and operations["sqrt"] == 0
    assert operations["sin"] == operations["cos"] == table2.n_tubes
