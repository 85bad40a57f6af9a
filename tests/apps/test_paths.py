"""Actuator paths: the Table 6 presets, warm-started path following, snap detection, CSV output
and the ``path`` subcommand."""

import csv
import math

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.cli import main
from ctr_casadi.apps.paths import path_lengths
from ctr_casadi.description.presets import TABLE6, table6_path

from ..conftest import SAME_ROOT


@pytest.fixture(scope="module")
def path3():
    return cc.presets.table6_path(3)


@pytest.fixture(scope="module")
def warm_result(table5_cosserat, path3):
    return cc.follow_path(table5_cosserat, path3)


# --- Table 6 conversion -------------------------------------------------------------------
def test_table6_paths_start_end_and_sample_counts(table5):
    # samples after the start = max over actuators of ceil(|end - start| / |increment|)
    expected_samples = {1: 360, 2: 360, 3: 113, 4: 338}
    for k, (d1e, d2e, _, _, a1e, a2e, _, _) in TABLE6.items():
        acts = cc.presets.table6_path(k)
        assert len(acts) == expected_samples[k] + 1
        np.testing.assert_array_equal(acts[0].q, [0.0, 0.0, 0.195, 0.115])
        np.testing.assert_allclose(acts[-1].q, [math.radians(a1e), math.radians(a2e), d1e / 1e3, d2e / 1e3],
                                   rtol=0, atol=1e-15)
        for a in acts:
            a.validate_for(table5)  # every sample is a valid actuation of the Table 5 robot


def test_table6_increments_follow_the_documented_signs():
    # path 3: dD = (0.6, -0.3) mm are insertion steps, so beta moves by (-0.6, +0.3) mm
    acts = cc.presets.table6_path(3)
    np.testing.assert_allclose(acts[1].q - acts[0].q,
                               [math.radians(0.8), math.radians(-0.8), -0.6e-3, 0.3e-3], rtol=1e-12, atol=1e-15)
    # path 1: beta_2 reaches its end 110 mm after 25 samples and then stays there
    acts = cc.presets.table6_path(1)
    assert acts[25].beta[1] == pytest.approx(0.110, abs=1e-15)
    assert acts[26].beta[1] == acts[25].beta[1]
    assert acts[26].alpha[0] > acts[25].alpha[0]


def test_table6_stride_keeps_start_and_end():
    full = table6_path(3)
    strided = table6_path(3, stride=6)
    assert len(strided) == 20
    np.testing.assert_array_equal(strided[0].q, full[0].q)
    np.testing.assert_array_equal(strided[-1].q, full[-1].q)
    np.testing.assert_array_equal(strided[1].q, full[6].q)


@pytest.mark.parametrize("k, stride", [(0, 1), (5, 1), (1.5, 1), (1, 0), (1, 2.5)])
def test_table6_bad_arguments(k, stride):
    with pytest.raises(ValueError):
        table6_path(k, stride=stride)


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


def test_warm_starts_need_fewer_iterations_than_cold_starts(table5_cosserat, path3, warm_result):
    cold = cc.follow_path(table5_cosserat, path3, settings=cc.PathSettings(warm_start=False))
    assert cold.converged
    assert not any(step.warm_started for step in cold.steps)
    assert all(step.warm_started for step in warm_result.steps[1:])
    assert warm_result.iterations.sum() < cold.iterations.sum()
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


# --- command line -------------------------------------------------------------------------
def test_cli_path_writes_rrd_csv_and_plot(tmp_path, capsys):
    rrd, png, table = tmp_path / "p.rrd", tmp_path / "p.png", tmp_path / "p.csv"
    code = main(["path", "--preset", "table6-3", "--steps", "10", "--stride", "4",
                 "--rerun", str(rrd), "--plot", str(png), "--csv", str(table)])
    out = capsys.readouterr()
    assert code == 0
    assert "30 steps" in out.out and "30 converged" in out.out
    assert "[" in out.err and "30/30" in out.err  # the progress bar, on stderr
    for path in (rrd, png, table):
        assert path.stat().st_size > 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, field",
    [
        (["path", "--preset", "table6-9"], "Table 6 path"),
        (["path", "--preset", "table7-1"], "--preset"),
        (["path", "--preset", "table6-1", "--rerun", "out.txt"], "--rerun"),
        (["path", "--preset", "table6-1", "--plot", "out.jpg"], "--plot"),
        (["path", "--preset", "table6-1", "--stride", "0"], "stride"),
        (["path", "--preset", "table6-1", "--rerun-grpc-port", "9000"], "--rerun-serve"),
    ],
)
def test_cli_path_bad_input_is_one_line(argv, field, capsys):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and field in err


def test_cold_start_onto_the_unstable_branch_flips_the_determinant():
    robot = snap_robot()
    model = cc.CosseratModel(robot, steps_per_segment=10)
    alphas = np.linspace(0.0, math.pi, 13)
    actuations = [cc.Actuation((a, 0.0), (0.2, 0.2)) for a in alphas]
    cold = cc.follow_path(model, actuations, settings=cc.PathSettings(warm_start=False))
    warm = cc.follow_path(model, actuations)
    # at alpha = pi the zero guess converges to the symmetric equilibrium (tip in the x-z plane),
    # which is not the stable one the warm-started sweep reaches (mirror pair, tip off the plane)
    at_pi_cold, at_pi_warm = cold.steps[-1], warm.steps[-1]
    assert at_pi_cold.solution.converged and at_pi_warm.solution.converged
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
