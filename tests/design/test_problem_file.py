"""The problem file of ``ctr-casadi design``: a valid file reads into the arguments of
``optimize`` (robot relative to the file, targets from a CSV), and every bad file is refused by the
command with one line on stderr naming the key and the rule (exit 2, before any model is built).
The example problem of docs/design.md is solved end to end by the command (VM, small settings)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.cli import main
from ctr_casadi.design.problem_file import read_problem

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "design" / "two_tubes.toml"
VALID = '''robot = "robot.toml"
free = ["precurvature", "curved_length[1]"]
targets = "targets.csv"
[bounds]
"precurvature[0]" = [0.0, 30.0]
[load]
tip_forces = { "0" = [0.0, -0.01, 0.0] }
point_forces = [[0.05, 0.0, 0.01, 0.0]]
[corridor]
centerline = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.02, 0.0, 0.15]]
radius = 0.005
[settings]
pieces_per_section = 2
backend = "vm"
'''


def write(folder: Path, text: str, targets: str = "x,y,z\n0.01,0.0,0.19\n0.0,0.02,0.18\n") -> Path:
    cc.presets.table5().to_file(folder / "robot.toml")
    (folder / "targets.csv").write_text(targets)
    path = folder / "problem.toml"
    path.write_text(text)
    return path


def test_a_valid_problem_file_reads_into_the_arguments(tmp_path):
    problem = read_problem(write(tmp_path, VALID))
    assert problem.robot.n_tubes == 2 and problem.free == ("precurvature", "curved_length[1]")
    np.testing.assert_array_equal(problem.targets, [[0.01, 0.0, 0.19], [0.0, 0.02, 0.18]])
    assert problem.loads.tip_forces[0] == (0.0, -0.01, 0.0) and problem.loads.point_forces[0][0] == 0.05
    assert problem.corridor == cc.design.Corridor.from_polyline([[0, 0, 0], [0, 0, 0.1], [0.02, 0, 0.15]], 0.005)
    assert problem.settings.pieces_per_section == 2 and problem.settings.build.backend == "vm"
    design = cc.design.DesignProblem(**problem.arguments())  # accepted as it is by the library
    assert design.space.size == 3 and design.model.n_tubes == 2


@pytest.mark.parametrize("change, message", [
    (("free = [", "fre = ["), "unknown key 'fre'; did you mean 'free'?"),
    (("pieces_per_section", "pieces_per_sectoin"), "unknown key 'pieces_per_sectoin'; did you mean 'pieces_per_section'?"),
    (("tip_forces", "tip_force"), "[load]: unknown key 'tip_force'; did you mean 'tip_forces'?"),
    (("radius = 0.005", "radius = -0.005"), "[corridor] radius must be > 0"),
    (("centerline = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]", "centerline = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]"),
     "[corridor] centerline point 1 repeats the point before it"),
    (("centerline = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.02, 0.0, 0.15]]", 'file = "corridor.csv"'),
     "[corridor] corridor file"),
    (('"precurvature[0]" = [0.0, 30.0]', '"precurvature[0]" = [30.0, 0.0]'), "must have low <= high"),
    (('"curved_length[1]"', '"curved_lenght[1]"'), "did you mean 'curved_length'?"),
    (("pieces_per_section = 2", "pieces_per_section = 0"), "[settings] pieces_per_section must be an integer in [1, 50]"),
    (('backend = "vm"', 'backend = "gpu"'), "backend must be one of"),
    (('robot = "robot.toml"', 'robot = "tabel5"'), 'did you mean "table5"'),
    (('targets = "targets.csv"', 'targets = [[0.0, 0.1]]'), "targets must be a (K, 3) array"),
    (('targets = "targets.csv"', 'targets = "missing.csv"'), "targets: cannot read"),
    (("[settings]", "[settings"), "is not valid TOML"),
])
def test_a_bad_problem_file_is_one_line_naming_the_key(tmp_path, capsys, change, message):
    path = write(tmp_path, VALID.replace(*change))
    assert main(["design", str(path), "-o", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ctr-casadi: error: ") and message in lines[0], captured.err
    assert not (tmp_path / "out").exists()


def test_a_targets_file_without_its_header_is_refused(tmp_path):
    with pytest.raises(ValueError, match="must start with the header x,y,z"):
        read_problem(write(tmp_path, VALID, targets="0.01,0.0,0.19\n"))


def test_the_documented_example_is_solved_by_the_command(tmp_path, capsys):
    text = EXAMPLE.read_text().replace("[settings]\n", '[settings]\nbackend = "vm"\n')
    problem = tmp_path / "two_tubes.toml"
    problem.write_text(text)
    (tmp_path / "two_tubes_targets.csv").write_text((EXAMPLE.parent / "two_tubes_targets.csv").read_text())
    assert main(["design", str(problem), "-o", str(tmp_path / "out")]) == 0
    assert "every target verified" in capsys.readouterr().out
    robot = cc.Robot.from_file(tmp_path / "out" / "robot.toml")
    targets = np.loadtxt(tmp_path / "two_tubes_targets.csv", delimiter=",", skiprows=1)
    actuations = np.loadtxt(tmp_path / "out" / "actuations.csv", delimiter=",", skiprows=1)
    model = cc.PCSModel(robot, pieces_per_section=2, point_force_slots=0)
    loads = cc.Loads(tip_forces={0: (0.0, -0.01, 0.0)})
    for q, target in zip(actuations, targets):  # the written robot and actuations reach the targets
        solution = model.solve(cc.Actuation.from_q(q), loads)
        assert solution.converged and np.linalg.norm(solution.tip_position - target) <= 1e-4
