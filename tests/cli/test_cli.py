"""The ctr-casadi command line: JSON output, the ``path`` subcommand's outputs, and one clear line
for bad input."""

import csv
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.apps.actuation_files import write_actuations_csv
from ctr_casadi.cli import main
from ctr_casadi.cli.commands import demo_actuation
from ctr_casadi.codegen.backend import using
from ctr_casadi.policy.settings import find_compiler

from ..conftest import ROUND_OFF

SOLVE = ["solve", "--robot", "table2", "--alpha", "0", "1.5708", "3.1416", "--beta", "0.12", "0.07", "0.06"]
TABLE3 = ["--tip-force", "0", "0", "0", "-0.1", "--tip-force", "1", "0", "0.1", "0", "--tip-force", "2", "-0.2", "0", "0"]


def test_solve_json(capsys):
    assert main(SOLVE + TABLE3 + ["--json", "--steps", "20"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("tip_position", "converged", "residual_norm", "iterations", "solve_time_s"):
        assert key in out
    assert out["converged"] is True and len(out["tip_position"]) == 3


def test_solve_json_pcs_order4(capsys):
    assert main(SOLVE + TABLE3 + ["--json", "--model", "pcs", "--order", "4", "--pieces", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "pcs" and out["converged"] is True


def test_entry_point_runs_as_a_program():
    result = subprocess.run(
        [sys.executable, "-m", "ctr_casadi.cli"] + SOLVE + ["--json", "--steps", "10"],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["converged"] is True


@pytest.mark.parametrize(
    "argv, message",
    [
        (SOLVE[:-1], "beta must have length 3"),
        (SOLVE + ["--tip-force", "7", "0", "0", "1"], "tip_forces names tube 7"),
        (SOLVE + ["--tip-force", "x", "0", "0", "1"], "TUBE must be a tube index"),
        (SOLVE + ["--point-force", "0.5", "0", "0", "1"], "outside the exposed robot"),
        (SOLVE + ["--gravity", "1", "2"], "--gravity takes no value or 3 values"),
        (["solve", "--robot", "table9", "--alpha", "0", "--beta", "0"],
         "--robot must be a preset (table2, table5) or a .toml robot file, got 'table9'"),
        (["solve", "--alpha", "0", "nan", "0", "--beta", "0.12", "0.07", "0.06"], "finite"),
        (["solve", "--alpha", "0", "0", "0", "--beta", "0.12", "0.13", "0.06"], "beta must be non-increasing"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_non_converged_exit_status(capsys, monkeypatch):
    import ctr_casadi.cli.commands as commands
    from ctr_casadi.numerics.settings import SolverSettings

    real = commands.make_model

    def impatient(args, robot):
        model = real(args, robot)
        model.settings = SolverSettings(max_iter=1, continuation=False)
        return model

    monkeypatch.setattr(commands, "make_model", impatient)
    assert main(SOLVE + TABLE3 + ["--json", "--steps", "10"]) == 1
    printed = json.loads(capsys.readouterr().out)
    assert printed["converged"] is False and printed["status"] == "ITERATION_LIMIT"
    # the text output says why, not only "converged False"
    assert main(SOLVE + TABLE3 + ["--steps", "10"]) == 1
    out = capsys.readouterr().out
    assert "ITERATION_LIMIT" in out and cc.SolveStatus.ITERATION_LIMIT.reason in out


def test_demo_writes_plot_and_converges(tmp_path, capsys):
    plot = tmp_path / "demo.png"
    assert main(["demo", "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "converged      True" in out and "pcs            tip error" in out
    assert plot.stat().st_size > 10_000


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
        (["path", "--preset", "table6-9"], "--preset must be table6-1 .. table6-4, got 'table6-9'"),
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


@pytest.mark.parametrize(
    "argv, message",
    [
        (["solve", "--alpah", "0", "0", "0", "--beta", "0.12", "0.07", "0.06"],
         "unrecognized option --alpah (did you mean --alpha?)"),
        (["solve", "--alp", "0", "0", "0", "--beta", "0.12", "0.07", "0.06"], "unrecognized option --alp"),
        (["path", "--preset", "table6-1", "--rerun-spwan"], "did you mean --rerun-spawn?"),
    ],
)
def test_misspelled_and_abbreviated_options_are_named_first(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "required" not in err
    assert err.count("\n") == 1


def test_negative_numbers_are_values_not_options(capsys):
    assert main(SOLVE + ["--model", "pcc", "--tip-force", "0", "-0.1", "0", "-1e-3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["converged"] is True


def test_a_viewer_that_cannot_start_fails_fast_with_one_line(capsys, monkeypatch):
    import time

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    start = time.perf_counter()
    assert main(["path", "--preset", "table6-1", "--stride", "40", "--model", "pcc", "--rerun-spawn"]) == 2
    assert time.perf_counter() - start < 10
    err = capsys.readouterr().err
    assert "cannot spawn a Rerun viewer: no display" in err and err.count("\n") == 1


def test_a_server_that_cannot_bind_its_port_fails_fast(capsys):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        argv = ["path", "--preset", "table6-1", "--stride", "40", "--model", "pcc", "--rerun-serve",
                "--rerun-grpc-port", str(port)]
        assert main(argv) == 2
    assert "cannot serve the recording" in capsys.readouterr().err


# --- a lab's own robot: --robot FILE.toml, --actuations FILE.csv, units, validation first ----------
def _tube(inner_mm, outer_mm, straight, curved, kappa, name):
    return cc.Tube(inner_mm * 1e-3, outer_mm * 1e-3, straight, curved, kappa, 70e9, 26.3e9, name=name)


LAB_ROBOTS = {
    2: cc.Robot((_tube(0.86, 1.16, 0.22, 0.08, 10.0, "inner"), _tube(1.6, 2.0, 0.13, 0.05, 8.0, "outer")),
                name="lab2"),
    4: cc.Robot((_tube(0.4, 0.6, 0.30, 0.06, 10.0, "t1"), _tube(0.7, 0.9, 0.20, 0.05, 8.0, "t2"),
                 _tube(1.0, 1.2, 0.14, 0.04, 6.0, "t3"), _tube(1.3, 1.5, 0.08, 0.04, 5.0, "t4")), name="lab4"),
}
#: A valid actuation of each lab robot, and a short path from it (alpha turning, beta inserting).
LAB_ACTUATIONS = {2: ((0.0, 1.0), (0.15, 0.06)), 4: ((0.0, 0.5, 1.0, 2.0), (0.2, 0.12, 0.07, 0.03))}
PCS1 = ["--model", "pcs", "--pieces", "1"]


@pytest.fixture(scope="module")
def robot_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robots")
    files = {}
    for n, robot in LAB_ROBOTS.items():
        robot.to_file(folder / f"lab{n}.toml")
        files[n] = str(folder / f"lab{n}.toml")
    return files


def _lab_path(n, steps=4):
    alpha, beta = (np.array(v) for v in LAB_ACTUATIONS[n])
    return np.array([np.concatenate([alpha + 0.2 * k, beta - 0.002 * k]) for k in range(steps)])


@pytest.mark.parametrize("n", [2, 4])
def test_a_robot_file_solves_as_model_solve_does(robot_files, capsys, n):
    alpha, beta = LAB_ACTUATIONS[n]
    argv = ["solve", "--robot", robot_files[n], "--alpha", *map(repr, alpha), "--beta", *map(repr, beta)]
    assert main(argv + PCS1 + ["--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    reference = cc.PCSModel(LAB_ROBOTS[n], pieces_per_section=1).solve(cc.Actuation(alpha, beta))
    assert reference.converged and printed["converged"] is True
    np.testing.assert_allclose(printed["tip_position"], reference.tip_position, rtol=0, atol=ROUND_OFF)


@pytest.mark.parametrize("n", [2, 4])
def test_a_path_file_on_a_robot_file_follows_as_follow_path_does(robot_files, tmp_path, capsys, n):
    steps, out = tmp_path / "steps.csv", tmp_path / "out.csv"
    write_actuations_csv(steps, _lab_path(n))
    argv = ["path", "--robot", robot_files[n], "--actuations", str(steps), "--csv", str(out), *PCS1]
    assert main(argv) == 0
    assert "steps.csv: 4 steps" in capsys.readouterr().out
    with open(out) as handle:
        rows = list(csv.DictReader(handle))
    tips = np.array([[float(row[f"tip_{c}"]) for c in "xyz"] for row in rows])
    model = cc.PCSModel(LAB_ROBOTS[n], pieces_per_section=1)
    reference = cc.follow_path(model, _lab_path(n), progress=False)
    assert reference.converged
    np.testing.assert_allclose(tips, reference.tip_positions, rtol=0, atol=ROUND_OFF)
    # the first step is a cold solve: the one model.solve gives
    np.testing.assert_allclose(tips[0], model.solve(cc.Actuation.from_q(_lab_path(n)[0])).tip_position,
                               rtol=0, atol=ROUND_OFF)


def test_demo_on_a_robot_file_uses_the_documented_actuation_and_no_load(robot_files, tmp_path, capsys):
    plot = tmp_path / "demo.png"
    assert main(["demo", "--robot", robot_files[4], "--model", "pcc", "--no-compare", "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "lab4 robot under no load" in out and "converged      True" in out and plot.exists()
    robot = LAB_ROBOTS[4]
    actuation = demo_actuation(robot)
    lengths = np.array([tube.length for tube in robot.tubes])
    tips = actuation.tip_arc_lengths(robot)
    assert actuation.alpha == (0.0,) * 4
    np.testing.assert_allclose(np.diff(tips), np.diff(lengths) / 2, rtol=0, atol=ROUND_OFF)
    assert tips[-1] == pytest.approx(robot.tubes[-1].curved_length + robot.tubes[-1].straight_length / 2,
                                     rel=0, abs=ROUND_OFF)


def test_a_bare_command_lists_the_commands(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert "a command is required: demo, solve, path" in err and err.count("\n") == 1


def _bad_steps(tmp_path, rows: str) -> str:
    target = tmp_path / "mypath.csv"
    target.write_text("alpha_1,alpha_2,beta_1,beta_2\n" + rows)
    return str(target)


@pytest.mark.parametrize(
    "make_argv, message",
    [
        (lambda tmp, files: ["solve", "--robot", str(tmp / "nope.toml"), "--alpha", "0", "--beta", "0"],
         "--robot: robot file"),
        (lambda tmp, files: ["solve", "--robot", "x", "--alpha", "0", "--beta", "0"],
         "--robot must be a preset (table2, table5) or a .toml robot file, got 'x'"),
        (lambda tmp, files: ["solve", "--robot", files[4], "--alpha", "0", "0", "0", "0", "--beta", "0.2", "0.12", "0.07"],
         "beta must have length 4 (one per tube of the robot), got 3"),
        (lambda tmp, files: ["solve", "--alpha", "0", "0", "0", "--beta", "120", "70", "60"],
         "(beta is in m: 120 looks like mm)"),
        (lambda tmp, files: ["solve", "--alpha", "0", "0", "0", "--beta", "-60", "-70", "-120"],
         "beta must be >= 0, got beta[0] = -60000 mm (the base of a tube is behind the base plate) (beta is in m"),
        (lambda tmp, files: ["path", "--robot", files[2], "--actuations", _bad_steps(tmp, "0,0,0.15,0.06\n" * 5 + "0,0,0.05,0.06\n")],
         "mypath.csv: line 7: beta must be non-increasing"),
        (lambda tmp, files: ["path", "--robot", files[4], "--actuations", _bad_steps(tmp, "0,0,0.15,0.06\n")],
         "(the robot has 4 tubes)"),
        (lambda tmp, files: ["path", "--robot", files[2], "--actuations", _bad_steps(tmp, "0,0,0.15\n")],
         "mypath.csv: line 2: too few columns"),
        (lambda tmp, files: ["path", "--robot", files[2], "--actuations", _bad_steps(tmp, "0,deg,0.15,0.06\n")],
         "mypath.csv: line 2: column alpha_2: expected a number, got 'deg'"),
        (lambda tmp, files: ["path", "--robot", files[2], "--actuations", str(tmp / "none.csv")], "no such actuation file"),
        (lambda tmp, files: ["path", "--preset", "table6-1", "--actuations", "a.csv"], "not allowed with argument"),
        (lambda tmp, files: ["path"], "one of the arguments --preset --actuations is required"),
        (lambda tmp, files: ["path", "--preset", "table6-1", "--robot", files[2]], "--robot does not apply to --preset"),
        (lambda tmp, files: ["path", "--preset", "table6-1", "--stride", "0"], "--stride must be an integer >= 1"),
        (lambda tmp, files: ["path", "--robot", files[2], "--actuations", _bad_steps(tmp, "0,0,0.15,0.06\n"),
                             "--point-force", "0.5", "0", "0", "1"],
         "mypath.csv: step 0: point_forces[0] is at s = 0.5 m, outside the exposed robot [0, 0.15] m"),
    ],
)
def test_every_bad_robot_file_row_and_unit_is_one_line(tmp_path, robot_files, capsys, make_argv, message):
    assert main(make_argv(tmp_path, robot_files)) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("ctr-casadi: error: ")


def test_implausible_units_warn_in_one_line_and_still_solve(tmp_path, capsys):
    degrees = ["solve", "--alpha", "0", "90", "180", "--beta", "0.12", "0.07", "0.06", "--model", "pcc", "--json"]
    assert main(degrees) == 0
    err = capsys.readouterr().err
    assert err == ("ctr-casadi: warning: alpha is in rad: alpha[2] = 180 (over four turns, 25.13 rad) looks like "
                   "degrees (3.14159 rad)\n")
    with pytest.warns(cc.description.robot.ImplausibleValueWarning):  # diameters in mm, given as m
        in_mm = cc.Robot(tuple(dataclasses.replace(t, inner_diameter=t.inner_diameter * 1e3,
                                                   outer_diameter=t.outer_diameter * 1e3) for t in LAB_ROBOTS[2].tubes))
    in_mm.to_file(tmp_path / "mm.toml")
    assert main(["solve", "--robot", str(tmp_path / "mm.toml"), "--alpha", "0", "0", "--beta", "0.15", "0.06",
                 "--model", "pcc", "--json"]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 4 and all(line.startswith("ctr-casadi: warning: ") for line in lines)
    assert all("diameters are in metres" in line for line in lines)


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler: nothing would be built anyway")
@pytest.mark.parametrize(
    "make_argv, message",
    [
        (lambda tmp, files: ["solve", "--alpha", "0", "0", "--beta", "0.12", "0.07", "0.06"], "alpha must have length 3"),
        (lambda tmp, files: ["solve", "--robot", files[4], "--model", "cosserat", "--alpha", "0", "0", "0", "0",
                             "--beta", "0.12", "0.2", "0.07", "0.03"], "beta must be non-increasing"),
        (lambda tmp, files: ["path", "--robot", files[2], "--actuations", _bad_steps(tmp, "0,0,0.15,0.06\n0,0,0.05,0.06\n")],
         "mypath.csv: line 3: beta must be non-increasing"),
        (lambda tmp, files: ["demo", "--robot", files[2], "--tip-force", "5", "0", "0", "1"], "tip_forces names tube 5"),
    ],
)
def test_bad_input_fails_before_any_library_is_built(tmp_path, robot_files, monkeypatch, capsys, make_argv, message):
    fresh = tmp_path / "fresh_build"
    monkeypatch.setenv("CTR_CASADI_BUILD_DIR", str(fresh))
    argv = make_argv(tmp_path, robot_files)
    with using("c"):
        assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not fresh.exists()
