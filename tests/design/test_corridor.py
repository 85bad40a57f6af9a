"""The access corridor of the design NLP: the polyline distance against a closed form, the smooth
rows conservative (smooth inside => exactly inside) and tight, the kernels' split corridor
derivatives equal to CasADi's AD through the rows, a 2-tube design through an L-shaped corridor
checked by our own cold solve, and the refused inputs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen.functions import FunctionBuildSettings
from ctr_casadi.design import kernels, polyline
from ctr_casadi.design.corridor import Corridor

LEG, RUN = 0.12, 0.05  # the L: up the insertion axis for LEG, then along +x for RUN (m)
L_POINTS = [[0.0, 0.0, 0.0], [0.0, 0.0, LEG], [RUN, 0.0, LEG]]


def l_distance(points) -> np.ndarray:
    """Closed-form distance to the L polyline: legs along z (x = y = 0) and along x (y = 0, z = LEG)."""
    x, y, z = np.asarray(points, dtype=float).T
    up = np.sqrt(x**2 + y**2 + (z - np.clip(z, 0.0, LEG)) ** 2)
    across = np.sqrt((x - np.clip(x, 0.0, RUN)) ** 2 + y**2 + (z - LEG) ** 2)
    return np.minimum(up, across)


def random_points(count=4000, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform([-0.02, -0.02, -0.01], [0.07, 0.02, 0.14], size=(count, 3))


def smooth_values(corridor, points):
    f = polyline.row_function(len(corridor.centerline), corridor.open_exit)
    return np.asarray(f.map(len(points))(np.asarray(points).T, corridor.parameters())).ravel()


def test_polyline_distance_matches_the_closed_form():
    corridor = Corridor.from_polyline(L_POINTS, 0.006, clearance=0.001, open_exit=False)
    points = random_points()
    rho = 0.005
    np.testing.assert_allclose(corridor.wall_distance(points), rho - l_distance(points), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(corridor.inside(points), l_distance(points) <= rho)
    np.testing.assert_allclose(corridor.exact_values(points), np.minimum(
        *[(d**2 - rho**2) / rho**2 for d in (np.sqrt(points[:, 0] ** 2 + points[:, 1] ** 2 + (points[:, 2] - np.clip(points[:, 2], 0, LEG)) ** 2),
                                             np.sqrt((points[:, 0] - np.clip(points[:, 0], 0, RUN)) ** 2 + points[:, 1] ** 2 + (points[:, 2] - LEG) ** 2))]),
        rtol=0, atol=1e-12)
    # an open exit admits the half-space x > RUN as well
    opened = Corridor.from_polyline(L_POINTS, 0.006, clearance=0.001)
    np.testing.assert_array_equal(opened.inside(points), (l_distance(points) <= rho) | (points[:, 0] > RUN))


@pytest.mark.parametrize("corridor", [Corridor.from_polyline(L_POINTS, 0.006, open_exit=False),
                                      Corridor.from_polyline(L_POINTS, [0.004, 0.008, 0.005], margin=0.05),
                                      Corridor.arc()], ids=["L", "L tapered", "arc"])
def test_smooth_rows_are_conservative_and_tight(corridor):
    points = random_points(6000, seed=1)
    smooth, exact = smooth_values(corridor, points), corridor.exact_values(points)
    assert np.any(smooth <= 0) and np.any(smooth > 0)
    assert np.all(exact <= smooth + 1e-12)  # so smooth <= 0 implies exactly inside
    if not isinstance(corridor.radius, tuple):  # constant radius: margin + the rounded clamp (2 (5 %)^2)
        assert np.all(smooth <= exact + corridor.margin + 2 * polyline.PROJECTION_SMOOTHING**2)


def test_split_corridor_derivatives_equal_the_ad_of_the_rows():
    captured = {}
    original = kernels._functions
    settings = cc.design.DesignSettings(pieces_per_section=1, build=FunctionBuildSettings(backend="vm"))
    problem = cc.design.DesignProblem(cc.presets.table5(), [[0.02, 0.0, 0.15]], settings=settings,
                                      corridor=Corridor.from_polyline(L_POINTS, 0.01))
    try:
        kernels._functions = lambda *args: captured.setdefault("args", args) and original(*args)
        split = kernels.TargetKernels(problem, problem.variant(), 1).functions
    finally:
        kernels._functions = original
    reference = original(*captured["args"][:-1], None)  # CasADi's AD through the rows
    rng = np.random.default_rng(2)
    description = kernels.TargetKernels(problem, problem.variant(), 1)
    y = np.concatenate([[0.3, -0.2, -0.05, 10.0], np.zeros(description.n_unknowns)]) + rng.normal(scale=0.05, size=description.n_y)
    args = [y, problem.space.start, problem.w, problem.kernel_parameters(problem.variant()), [0.02, 0.0, 0.15], 1.5,
            rng.normal(size=description.n_g), rng.normal(size=3)]
    for role, count in (("J", 4), ("H", 8)):
        for ours, theirs in zip(split[role](*args[:count]), reference[role](*args[:count])):
            ours, theirs = np.asarray(ours), np.asarray(theirs)
            assert np.max(np.abs(ours - theirs)) <= 1e-12 * max(1.0, np.max(np.abs(theirs)))


def test_two_tube_design_bends_through_an_l_shaped_corridor():
    corridor = Corridor.from_polyline(L_POINTS, 0.012, clearance=0.0004, open_exit=False)
    targets = np.array([[0.035, 0.0, LEG], [0.030, 0.004, LEG + 0.003]])  # around the corner
    rho = 0.012 - 0.0004
    # the straight line to every target leaves the corridor: the backbone has to bend
    for target in targets:
        assert np.max(l_distance(np.outer(np.linspace(0, 1, 200), target))) > rho
    settings = cc.design.DesignSettings(pieces_per_section=2, max_iter=120, initial_samples=60, verify_cosserat=False,
                                        build=FunctionBuildSettings(backend="vm"))
    result = cc.design.optimize(cc.presets.table5(), targets, free=("precurvature", "curved_length"), settings=settings,
                                corridor=corridor, bounds={"precurvature": (0.0, 60.0)})
    assert result.verified, result.table()
    # our own cold solves of the returned robot, checked against the closed-form distance
    model = cc.PCSModel(result.robot, pieces_per_section=2, point_force_slots=0)
    for q, target in zip(result.actuations, targets):
        solution = model.solve(cc.Actuation.from_q(q), cc.Loads())
        assert solution.converged and np.linalg.norm(solution.tip_position - target) <= 1e-4
        assert np.all(l_distance(solution.corners[1:]) <= rho)


@pytest.mark.parametrize("arguments, message", [
    (([[0.0, 0.0, 0.0]], 0.004), "centerline must have at least 2 points"),
    (([[0.0, 0.0, 0.0], [0.0, np.nan, 0.1]], 0.004), "centerline point 1 must be finite"),
    (([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.0, 0.0, 0.1]], 0.004), "centerline point 2 repeats the point before it"),
    (([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]], 0.0), "radius must be > 0"),
    (([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]], np.inf), "radius must be a finite number"),
    (([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]], [0.004]), "radius must be one number or one per centerline point"),
    (([[0.0, 0.0, 0.02], [0.0, 0.0, 0.1]], 0.004), "centerline must start at the base plate"),
    (([[0.0, 0.0, 0.0], [0.0, 0.0, 0.001]], [0.004, 0.006]), "radius must change by less than the segment length"),
])
def test_bad_polylines_are_refused_naming_the_field(arguments, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        Corridor.from_polyline(*arguments)


@pytest.mark.parametrize("option, message", [({"clearance": -1e-3}, "clearance must be >= 0"),
                                              ({"clearance": 0.004}, "radius must be > 0 and > clearance"),
                                              ({"margin": 0.0}, "margin must be in"), ({"open_exit": 1}, "open_exit")])
def test_bad_options_are_refused(option, message):
    with pytest.raises(ValueError, match=message):
        Corridor.from_polyline(L_POINTS, 0.004, **option)


def test_csv_file_reads_and_its_errors_name_the_line(tmp_path):
    path = tmp_path / "corridor.csv"
    path.write_text("x,y,z,radius\n0,0,0,0.006\n0,0,0.12,0.006\n0.05,0,0.12,0.005\n")
    assert Corridor.from_csv(path) == Corridor.from_polyline(L_POINTS, [0.006, 0.006, 0.005])
    for text, message in (("x,y\n0,0\n", "line 1: the header must be x,y,z"),
                          ("x,y,z\n0,0,0\n0,0,abc\n", "line 3: not a number"),
                          ("x,y,z\n0,0,0\n0,0\n", "line 3: expected 3 numbers"),
                          ("x,y,z\n0,0,0\n0,0,inf\n", "line 3: values must be finite"),
                          ("x,y,z\n0,0,0\n\n0,0,0\n", "line 4.*repeats the point before it"),
                          ("x,y,z\n0,0,0\n", "at least 2 points")):
        path.write_text(text)
        with pytest.raises(ValueError, match=message):
            Corridor.from_csv(path, radius=0.004)
    path.write_text("x,y,z\n0,0,0\n0,0,0.1\n")
    with pytest.raises(ValueError, match="radius is required"):
        Corridor.from_csv(path)
    with pytest.raises(ValueError, match="cannot read"):
        Corridor.from_csv(tmp_path / "missing.csv", radius=0.004)
