"""The ctr-casadi command line: JSON output, the ``path`` subcommand's outputs, and one clear line
for bad input."""

import json
import subprocess
import sys

import pytest

import ctr_casadi as cc
from ctr_casadi.cli import main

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
        (["solve", "--robot", "table9", "--alpha", "0", "--beta", "0"], "--robot must be one of"),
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
    from ctr_casadi.numerics.newton import SolverSettings

    real = commands.make_model

    def impatient(args, robot):
        model = real(args, robot)
        model.settings = SolverSettings(max_iter=1, continuation=False)
        model._solver = None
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
