"""Actuator paths: the path-length metric, warm-started path following, snap detection and CSV
output. (The Table 6 presets are tested in description/test_presets.py, the ``path`` subcommand in
cli/test_cli.py.)"""

import csv
import math

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.apps.paths import path_lengths
from ctr_casadi.description.robot import ImplausibleValueWarning
from ctr_casadi.description.presets import table6_path

from ..conftest import SAME_ROOT


@pytest.fixture(scope="module")
def path3():
    return cc.presets.table6_path(3)


@pytest.fixture(scope="module")
def warm_result(table5_cosserat, path3):
    return cc.follow_path(table5_cosserat, path3)


# --- path length -------------------------------------------------------------------------
def test_path_length_metric():
    acts = [cc.Actuation((0, 0), (0.2, 0.1)), cc.Actuation((0, 0), (0.197, 0.1)), cc.Actuation((0.1, 0), (0.197, 0.1))]
    np.testing.assert_allclose(path_lengths(acts, rotation_length=0.01), [0.0, 0.003, 0.003 + 0.001], rtol=1e-12)


# --- following a path ---------------------------------------------------------------------
def test_table6_path_converges_at_every_step(warm_result, path3):
    assert len(warm_result) == len(path3)
    assert warm_result.converged
    assert all(step.solution.converged for step in warm_result.steps)
    assert np.all(warm_result.residual_norms <= cc.SolverSettings().tolerance)
    assert warm_result.snaps == []  # a smooth path of a stable robot
    assert np.all(warm_result.stability_margins > 0)


def test_warm_and_cold_paths_reach_the_same_equilibria(table5_cosserat, path3, warm_result):
    cold = cc.follow_path(table5_cosserat, path3, settings=cc.PathSettings(warm_start=False))
    assert cold.converged
    assert not any(step.warm_started for step in cold.steps)
    assert all(step.warm_started for step in warm_result.steps[1:])
    # the warm solves answered by direct Newton from the previous root (one rootfinder call each)
    assert all(step.solution.strategy == "fast-newton" for step in warm_result.steps[1:])
    assert (warm_result.iterations[1:] == 1).all()
    # same equilibria either way: the warm start changes the path to the root, not the root
    np.testing.assert_allclose(warm_result.tip_positions, cold.tip_positions, rtol=0, atol=SAME_ROOT)


def snap_robot(straight_length=0.2):
    """Two tubes of equal bending stiffness, curved 0.1 m with kappa = 6 1/m, on long transmissions."""
    inner = cc.Tube(0.4e-3, 0.8e-3, straight_length, 0.1, 6.0, 70e9, 26e9)
    outer = cc.Tube(0.9e-3, 1.01e-3, straight_length, 0.1, 6.0, 70e9, 26e9)
    return cc.Robot((inner, outer))


def test_rotation_through_pi_snaps_and_is_flagged():
    robot = snap_robot()
    model = cc.CosseratModel(robot, steps_per_segment=10)
    alphas = np.linspace(0.0, 2 * math.pi, 25)  # 15 deg steps, alphas[12] = pi
    forward = cc.follow_path(model, [cc.Actuation((a, 0.0), (0.2, 0.2)) for a in alphas])
    backward = cc.follow_path(model, [cc.Actuation((a, 0.0), (0.2, 0.2)) for a in alphas[::-1]])
    assert forward.converged and backward.converged
    # the physics first: at alpha = pi the two sweeps sit on two different, mirror-image equilibria
    # (bistability), so the forward sweep must jump somewhere after pi
    tip_fwd_pi = forward.steps[12].solution.tip_position
    tip_bwd_pi = backward.steps[12].solution.tip_position
    assert np.linalg.norm(tip_fwd_pi - tip_bwd_pi) > 0.01
    np.testing.assert_allclose(tip_fwd_pi * [1, -1, 1], tip_bwd_pi, atol=1e-6)
    tip_steps = np.linalg.norm(np.diff(forward.tip_positions, axis=0), axis=1)
    jump_step = int(np.argmax(tip_steps)) + 1
    assert tip_steps[jump_step - 1] > 5 * np.median(tip_steps)
    # ... and the flag is raised exactly there (and nowhere else)
    assert forward.snaps == [jump_step] == [13]
    assert "unknowns-jump" in forward.steps[jump_step].snap_reasons
    assert backward.snaps == [13]
    # the stability indicator dips at the snap
    margins = forward.stability_margins
    assert margins[12] < 0.5 * np.median(margins)


def test_the_margins_go_to_zero_on_the_way_to_the_snap():
    """Issue 20's path to a snap: rotating tube 1 of the snap robot from 120 to 196 deg in 4 deg
    steps, the certificate's margin and the smallest singular value fall at every step toward
    the snap (to 18 % and 22 % of their values at 120 deg at the last step before it), and the
    step that jumps to the mirror branch is flagged; past it both recover."""
    model = cc.CosseratModel(snap_robot(), steps_per_segment=10)
    alphas = np.radians(np.arange(120, 200, 4))
    result = cc.follow_path(model, [cc.Actuation((a, 0.0), (0.2, 0.2)) for a in alphas], progress=False)
    assert result.converged and all(step.solution.stable for step in result.steps)
    (snap,) = result.snaps
    certificate = np.array([step.solution.certificate_margin for step in result.steps])
    singular = np.array([step.stability_margin for step in result.steps])
    assert np.all(np.diff(certificate[:snap]) < 0) and np.all(np.diff(singular[:snap]) <= 0)
    assert certificate[snap - 1] < 0.25 * certificate[0] and singular[snap - 1] < 0.25 * singular[0]
    assert certificate[snap] > certificate[snap - 1] and singular[snap] > singular[snap - 1]


def test_the_same_robot_does_not_snap_without_relative_rotation_through_pi():
    robot = snap_robot()
    model = cc.CosseratModel(robot, steps_per_segment=10)
    result = cc.follow_path(model, [cc.Actuation((a, 0.0), (0.2, 0.2)) for a in np.linspace(0, 2.5, 12)])
    assert result.converged and result.snaps == []


def test_unconverged_steps_are_reported(table5):
    strict = cc.CosseratModel(table5, steps_per_segment=10,
                              settings=cc.SolverSettings(max_iter=1, continuation=False))
    acts = table6_path(3, stride=20)
    result = cc.follow_path(strict, acts, settings=cc.PathSettings(warm_start=False))
    failed = [step for step in result.steps if not step.solution.converged]
    assert failed and not result.converged
    assert all(math.isnan(step.stability_margin) for step in failed)


def test_follow_path_bad_inputs(table5_cosserat, path3):
    with pytest.raises(ValueError, match="actuations"):
        cc.follow_path(table5_cosserat, [])
    with pytest.raises(ValueError, match="actuations\\[1\\]"):
        cc.follow_path(table5_cosserat, [path3[0], (0, 0, 0.2, 0.1)])
    with pytest.raises(ValueError, match="loads"):
        cc.follow_path(table5_cosserat, path3[:3], [cc.Loads()] * 2)
    for field, value in (("jump_threshold", 0.0), ("jump_factor", -1.0), ("rotation_length", float("nan")),
                         ("jump_window", 0)):
        with pytest.raises(ValueError, match=field):
            cc.PathSettings(**{field: value})


def test_loads_per_step(table5_cosserat, path3):
    loads = [cc.Loads(tip_forces={0: (0.0, 0.01 * k, 0.0)}) for k in range(4)]
    result = cc.follow_path(table5_cosserat, path3[:4], loads)
    assert result.converged
    assert [step.solution.loads for step in result.steps] == loads


def test_csv_has_one_row_per_step(warm_result, tmp_path):
    path = tmp_path / "path.csv"
    warm_result.write_csv(path)
    with open(path) as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(warm_result)
    tips = np.array([[float(r["tip_x"]), float(r["tip_y"]), float(r["tip_z"])] for r in rows])
    np.testing.assert_array_equal(tips, warm_result.tip_positions)
    assert all(r["converged"] == "1" for r in rows)


def test_cold_start_onto_the_unstable_branch_flips_the_determinant():
    robot = snap_robot()
    model = cc.CosseratModel(robot, steps_per_segment=10)
    alphas = np.linspace(0.0, math.pi, 13)
    actuations = [cc.Actuation((a, 0.0), (0.2, 0.2)) for a in alphas]
    cold = cc.follow_path(model, actuations, settings=cc.PathSettings(warm_start=False))
    warm = cc.follow_path(model, actuations)
    # at alpha = pi the zero guess converges to the symmetric equilibrium (tip in the x-z plane),
    # which is not the stable one the warm-started sweep reaches (mirror pair, tip off the plane):
    # a root, reported UNSTABLE, never converged
    at_pi_cold, at_pi_warm = cold.steps[-1], warm.steps[-1]
    assert at_pi_cold.solution.status is cc.SolveStatus.UNSTABLE and not at_pi_cold.solution.converged
    assert at_pi_warm.solution.converged and at_pi_warm.solution.stable
    assert abs(at_pi_cold.solution.tip_position[1]) < 1e-9
    assert abs(at_pi_warm.solution.tip_position[1]) > 0.005
    assert at_pi_cold.jacobian_det_sign == -at_pi_warm.jacobian_det_sign
    assert "det-sign-flip" in at_pi_cold.snap_reasons
    assert warm.snaps == []


def test_no_snap_is_flagged_before_there_is_a_reference_rate(table5):
    """A short smooth sweep: the first steps have no rate history to compare a jump with."""
    model = cc.CosseratModel(table5, steps_per_segment=10)
    actuations = [cc.Actuation((0.0, a), (0.195, 0.115)) for a in np.linspace(0.0, 2.4, 4)]
    result = cc.follow_path(model, actuations, cc.Loads(tip_forces={0: (0.05, 0.0, 0.0)}))
    assert all(step.solution.converged for step in result.steps)
    assert all(step.jacobian_det_sign == result.steps[0].jacobian_det_sign for step in result.steps)
    assert not any(step.snap for step in result.steps)


def test_a_step_whose_warm_solve_is_refuted_is_solved_again_cold():
    """Issue 20's rod (0.5 N along +x, F l^2 / EI = 23): from a zero guess direct Newton lands on
    the looped root, which the certificate refutes; the step is solved again on the cold path
    (model.solve, models.cold_resolve), and the next step warm-starts from that load-path root."""
    rod = cc.CosseratModel(cc.Robot((cc.Tube(0.0, 0.5e-3, 0.1, 0.0, 0.0, 70e9, 26e9),)), steps_per_segment=40)
    loads = [cc.Loads(tip_forces={0: (force, 0.0, 0.0)}) for force in (0.5, 0.49)]
    result = cc.follow_path(rod, [cc.Actuation((0.0,), (0.0,))] * 2, loads, guess=np.zeros(rod.n_unknowns))
    first, second = result.steps
    assert first.warm_started and first.solution.strategy == "cold-resolve+fast-newton+load-continuation"
    assert result.converged and all(step.solution.stable for step in result.steps)
    np.testing.assert_allclose(first.solution.tip_position[[0, 2]] * 1e3, (87.84, 29.30), atol=0.01)
    assert second.warm_started and second.solution.strategy == "fast-newton" and not second.snap
    assert first.jacobian_det_sign == second.jacobian_det_sign == rod.reference_det_sign


@pytest.mark.parametrize("fy", [0.0, 0.02, 0.2])
def test_symmetric_fork_is_not_reported_converged(fy):
    """At alpha = (pi/2, -pi/2) the cold solve lands on the symmetric shape, whose
    det sign (-1) is not the stable reference's: status UNSTABLE, stable False, never converged."""
    model = cc.CosseratModel(snap_robot(), steps_per_segment=10)
    solution = model.solve(cc.Actuation((math.pi / 2, -math.pi / 2), (0.2, 0.2)), cc.Loads(tip_forces={0: (0.0, fy, 0.0)}))
    assert solution.status is cc.SolveStatus.UNSTABLE
    assert not solution.converged and solution.stable is False
    assert model.stability(solution)[1] == -model.reference_det_sign
    assert solution.stability_margin > 0 and "unstable" in solution.reason


# --- the steps of a path: arrays, validation before any solve, unit warnings -------------------
@pytest.fixture(scope="module")
def table5_pcc(table5):
    return cc.PCCModel(table5)


def test_an_array_of_rows_is_the_same_path_as_a_list_of_actuations(table5_pcc):
    path = table6_path(1, stride=30)
    from_list = cc.follow_path(table5_pcc, path)
    from_array = cc.follow_path(table5_pcc, np.array([a.q for a in path]))
    assert len(from_array) == len(path) and from_array.converged
    np.testing.assert_array_equal(from_array.actuations, from_list.actuations)
    np.testing.assert_array_equal(from_array.tip_positions, from_list.tip_positions)


def _counting(model, monkeypatch) -> list:
    calls = []
    real = model.solve
    monkeypatch.setattr(model, "solve", lambda *args, **kwargs: calls.append(1) or real(*args, **kwargs))
    return calls


def test_every_step_is_checked_before_the_first_solve_and_named(table5_pcc, monkeypatch):
    calls = _counting(table5_pcc, monkeypatch)
    path = table6_path(1, stride=30)
    bad = list(path[:6]) + [cc.Actuation((0, 0), (0.1, 0.115))] + list(path[6:])
    with pytest.raises(ValueError, match=r"^actuations\[6\]: beta must be non-increasing"):
        cc.follow_path(table5_pcc, bad)
    rows = np.array([a.q for a in bad])
    with pytest.raises(ValueError, match=r"^actuations\[6\]: beta must be non-increasing"):
        cc.follow_path(table5_pcc, rows)
    with pytest.raises(ValueError, match=r"^actuations\[0\]: loads: point_forces\[0\] is at s = 0.5 m, outside "
                                         r"the exposed robot \[0, 0.095\] m"):
        cc.follow_path(table5_pcc, path, cc.Loads(point_forces=[(0.5, (0, 0, 1))]))
    with pytest.raises(ValueError, match=r"actuations must be a \(K, 4\) array"):
        cc.follow_path(table5_pcc, rows[:, :3])
    assert calls == []


def test_an_array_in_degrees_warns_once_naming_the_first_row(table5_pcc):
    rows = np.array([a.q for a in table6_path(1, stride=60)])
    rows[1:, 0] = np.degrees(rows[1:, 0]) + 30.0  # every row after the first in degrees
    with pytest.warns(ImplausibleValueWarning) as caught:
        result = cc.follow_path(table5_pcc, rows)
    messages = [str(w.message) for w in caught if "alpha is in rad" in str(w.message)]
    assert len(messages) == 1 and messages[0].startswith("actuations[1]: alpha is in rad")
    assert f"(and {len(rows) - 2} more rows)" in messages[0]
    assert len(result) == len(rows)  # valid, so followed as given
