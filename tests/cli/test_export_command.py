"""``ctr-casadi export``: the folder of ``cc.codegen.export`` from the command line; bad options
are one line on stderr, exit 2, and nothing written."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.cli import main
from ctr_casadi.codegen.export import default_actuation, export_files

from ..conftest import SAME_ROOT

ROOT = Path(__file__).resolve().parents[2]


def test_export_writes_the_folder_and_says_how_to_build_it(tmp_path, capsys):
    out = tmp_path / "robot"
    code = main(["export", "--robot", "table5", "--model", "pcs", "--pieces", "1", "--point-force-slots", "0",
                 "--name", "my_robot", "-o", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(export_files("my_robot"))  # no library without --compile
    assert "pcs model of table5 (2 tubes)" in printed and f"cmake -S {out} -B {out}/build" in printed
    header = (out / "my_robot_controller.h").read_text()
    assert "#define MY_ROBOT_N_W 15" in header  # 2 tubes, no point-force slot: 6 + 3 + 3 + 3


@pytest.mark.parametrize("arguments, message", [
    (["--name", "9lives"], "--name must be a C identifier"),
    (["--point-force-slots", "-1"], "--point-force-slots must be an integer >= 0"),
    (["--model", "cosserat", "--steps", "0"], "--steps must be an integer"),
    (["--robot", "table9"], "--robot"),
])
def test_bad_options_are_one_line_and_write_nothing(tmp_path, capsys, arguments, message):
    out = tmp_path / "robot"
    assert main(["export", *arguments, "-o", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and message in error
    assert not out.exists()


def test_output_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["export", "-o", str(tmp_path / "file")]) == 2
    assert "--output must be a folder" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not on PATH: the exported CMakeLists.txt cannot be built")
def test_a_four_tube_robot_file_exports_builds_with_cmake_and_solves_like_python(tmp_path, capsys):
    """A robot described only in a TOML file: `ctr-casadi export`, a CMake build of the folder, and
    the example's tip is the Python solve's at the example's documented actuation (the 2-tube
    walk of docs/your-robot.md runs the same chain in tests/test_your_robot.py). Debug build:
    -O0 compiles several times faster than the default Release and computes the same numbers to
    round-off."""
    robot_file = ROOT / "examples" / "robots" / "lab_4tube.toml"
    out = tmp_path / "four"
    assert main(["export", "--robot", str(robot_file), "--model", "pcs", "--pieces", "1", "--point-force-slots", "0",
                 "--name", "four", "-o", str(out)]) == 0
    capsys.readouterr()
    build = out / "build"
    subprocess.run(["cmake", "-S", str(out), "-B", str(build), "-DCMAKE_BUILD_TYPE=Debug"], check=True,
                   capture_output=True, text=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True, text=True)
    run = subprocess.run([str(build / "example")], capture_output=True, text=True, timeout=60)
    printed = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in run.stdout.splitlines() if line.strip()}
    robot = cc.Robot.from_file(robot_file)
    assert robot.n_tubes == 4
    python = cc.PCSModel(robot, pieces_per_section=1, point_force_slots=0).solve(default_actuation(robot))
    assert python.converged and run.returncode == 0, run.stdout + run.stderr
    np.testing.assert_allclose(printed["tip_position_m"], python.tip_position, rtol=0, atol=SAME_ROOT)
    assert int(printed["status"][0]) == int(python.status)
