"""Robot files (ctr_casadi/description/robot_file.py, docs/robot-file.md): an exact round trip
(bit for bit, calibration included), the shipped example files, ``load_robot``, and one-line
errors that name the file, the tube (1-based, innermost first) and the field."""

import dataclasses
import importlib
import math
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import ctr_casadi as cc
from ctr_casadi.description.calibration import Calibration
from ctr_casadi.description.robot import ImplausibleValueWarning
from ctr_casadi.description.robot_file import (PRESETS, load_robot, robot_document, robot_from_toml, robot_to_toml,
                                               write_preset_files)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "robots"
MM = 1e-3


def bits(robot: cc.Robot) -> bytes:
    """Every float of a robot (design vector, calibration) as raw bytes: -0.0 != 0.0 here."""
    values = list(robot.design_vector())
    if robot.calibration is not None:
        c = robot.calibration
        values += [*c.alpha_offset, *c.beta_offset, *np.ravel(c.rotation), *c.translation]
    return np.array(values, dtype=float).tobytes()


# --- round trip ----------------------------------------------------------------------------
def rotation_from(quaternion) -> tuple:
    w, x, y, z = np.asarray(quaternion) / np.linalg.norm(quaternion)
    return tuple(map(tuple, [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                             [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                             [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]))


finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def robots(draw):
    n = draw(st.integers(1, 4))
    diameters = sorted(draw(st.lists(st.floats(1e-6, 9e-3), min_size=2 * n, max_size=2 * n, unique=True)))
    if draw(st.booleans()):
        diameters[0] = 0.0  # a solid innermost rod
    tubes = []
    for k in range(n):
        straight, curved = draw(st.floats(0, 2)), draw(st.floats(0, 2))
        assume(straight + curved > 0)
        tubes.append(cc.Tube(diameters[2 * k], diameters[2 * k + 1], straight, curved, draw(finite),
                             draw(st.floats(1e6, 1e13)), draw(st.floats(1e6, 1e13)), draw(st.floats(0, 1e5)),
                             name=draw(st.text(max_size=12))))
    calibration = None
    if draw(st.booleans()):
        quaternion = draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4))
        assume(np.linalg.norm(quaternion) > 0.1)
        offsets = st.lists(finite, min_size=n, max_size=n)
        calibration = Calibration(draw(offsets), draw(offsets), rotation_from(quaternion),
                                  draw(st.lists(finite, min_size=3, max_size=3)), draw(st.text(max_size=40)))
    return cc.Robot(tubes, name=draw(st.text(max_size=20)), notes=draw(st.text(max_size=120)), calibration=calibration)


@settings(max_examples=60, deadline=None)
@given(robots())
def test_round_trip_is_exact(robot):
    back = robot_from_toml(robot_to_toml(robot), "robot.toml")
    assert back == robot
    assert bits(back) == bits(robot)


def test_file_round_trip_with_calibration(tmp_path, table2):
    calibration = Calibration((0.01, -0.02, 0.1 + 0.2), (1e-3, -0.0, 2.5e-4), rotation_from((0.9, 0.1, -0.3, 0.2)),
                              (0.1, -0.05, 0.3), "fit to 40 tips\r\nresidual 0.4 mm")
    tubes = [dataclasses.replace(t, name=n) for t, n in zip(table2.tubes, ("inner", "middle", "outer"))]
    robot = cc.Robot(tubes, name="lab", notes="line 1\nline 2 with \"quotes\" and \\\n", calibration=calibration)
    path = robot.to_file(tmp_path / "lab.toml")
    text = path.read_text()
    assert text.count("[[tubes]]") == 3 and "[calibration]" in text
    back = cc.Robot.from_file(path)
    assert back == robot and bits(back) == bits(robot)
    assert cc.Robot.from_file(str(path)) == robot


# --- shipped files, presets, load_robot -------------------------------------------------------
@pytest.mark.parametrize("name", ["table2", "table5"])
def test_preset_files_are_the_presets(name):
    preset = getattr(cc.presets, name)()
    robot = cc.Robot.from_file(EXAMPLES / f"{name}.toml")
    assert robot.tubes == preset.tubes
    assert robot.design_vector().tobytes() == preset.design_vector().tobytes()
    assert robot == load_robot(name) == load_robot(str(EXAMPLES / f"{name}.toml"))
    assert robot.name == name and f"Table {name[-1]}" in robot.notes and "Pourafzal" in robot.notes


def test_preset_files_are_up_to_date(tmp_path):
    # examples/robots/table*.toml are write_preset_files' output: regenerate them with it
    written = write_preset_files(tmp_path)
    assert sorted(p.name for p in written) == sorted(f"{name}.toml" for name in PRESETS)
    for path in written:
        assert path.read_text() == (EXAMPLES / path.name).read_text()


@pytest.mark.parametrize("name, n_tubes", [("lab_2tube", 2), ("lab_4tube", 4)])
def test_lab_files_load_cleanly(name, n_tubes, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot = load_robot(EXAMPLES / f"{name}.toml")
    assert robot.n_tubes == n_tubes and robot.name == name
    assert robot.tubes[0].name == "inner" and robot.tubes[-1].name == "outer"
    # what the notes promise: straightened strain kappa OD / 2 under 1 %
    assert all(t.precurvature * t.outer_diameter / 2 < 0.01 for t in robot.tubes)
    assert cc.Robot.from_file(robot.to_file(tmp_path / "again.toml")) == robot


def test_load_robot_errors(tmp_path):
    with pytest.raises(ValueError, match=r"^robot file .*nowhere\.toml does not exist$"):
        load_robot(str(tmp_path / "nowhere.toml"))
    with pytest.raises(ValueError, match=r"'tabel2' is neither a preset \(table2, table5\) \(did you mean \"table2\"\?\)"):
        load_robot("tabel2")
    with pytest.raises(ValueError, match="preset name"):
        load_robot(2)
    with pytest.raises(ValueError, match="is a directory"):
        cc.Robot.from_file(tmp_path)


# --- errors --------------------------------------------------------------------------------
def lab_document() -> dict:
    tubes = [cc.Tube(0.86 * MM, 1.16 * MM, 0.22, 0.08, 10.0, 70e9, 26.3e9, name="inner"),
             cc.Tube(1.3 * MM, 1.5 * MM, 0.16, 0.06, 9.0, 70e9, 26.3e9, name="middle"),
             cc.Tube(1.6 * MM, 2.0 * MM, 0.13, 0.05, 8.0, 70e9, 26.3e9)]
    return robot_document(cc.Robot(tubes, name="lab", calibration=Calibration((0.0,) * 3, (0.0,) * 3)))


def error_of(document: dict) -> str:
    with pytest.raises(ValueError) as error:
        robot_from_toml(tomli_w.dumps(document), "lab.toml")
    message = str(error.value)
    assert "\n" not in message and message.startswith("lab.toml: ")
    return message


def edited(path: tuple, value=None, delete: bool = False) -> dict:
    document = lab_document()
    table = document
    for key in path[:-1]:
        table = table[key]
    if delete:
        del table[path[-1]]
    else:
        table[path[-1]] = value
    return document


@pytest.mark.parametrize("path, value, delete, expected", [
    (("tubes", 1, "outer_diameter"), -2e-3, False, 'lab.toml: tube 2 ("middle"): outer_diameter must be > 0, got -2 mm'),
    (("tubes", 2, "inner_diameter"), 2e-3, False,
     "lab.toml: tube 3: inner_diameter must be < outer_diameter, got ID = 2 mm >= OD = 2 mm"),
    (("nmae",), "x", False, 'lab.toml: unknown key "nmae" (did you mean "name"?); the keys of the top level are'),
    (("densty",), 7000.0, False, 'lab.toml: unknown key "densty" (did you mean "density" in each [[tubes]] table?)'),
    (("beta_offset",), [0.0], False, 'lab.toml: unknown key "beta_offset" (did you mean "beta_offset" in the '
                                     '[calibration] table?)'),
    (("tubes", 0, "outer_diam"), 1e-3, False, 'lab.toml: tube 1 ("inner"): unknown key "outer_diam" (did you mean '
                                              '"outer_diameter"?); the keys of a tube are inner_diameter, '),
    (("calibration", "rotaton"), [], False, 'lab.toml: [calibration]: unknown key "rotaton" (did you mean "rotation"?)'),
    (("tubes", 1, "shear_modulus"), None, True, 'lab.toml: tube 2 ("middle"): missing shear_modulus (a tube needs '),
    (("tubes", 0, "precurvature"), "10 1/m", False,
     'lab.toml: tube 1 ("inner"): precurvature must be a number [1/m], got "10 1/m" (a string)'),
    (("tubes", 1, "youngs_modulus"), 10**400, False,
     'lab.toml: tube 2 ("middle"): youngs_modulus must be a finite number, got an integer of 401 digits'),
    (("tubes", 2, "density"), True, False, "lab.toml: tube 3: density must be a number [kg/m^3], got true (a boolean)"),
    (("tubes", 0, "name"), 3, False, "lab.toml: tube 1: name must be a string, got 3 (a number)"),
    (("tubes", 1, "inner_diameter"), 1.1e-3, False,
     'lab.toml: tube 1 ("inner") and tube 2 ("middle") do not nest: the outer_diameter of tube 1 ("inner") '
     '(1.16 mm) must be < the inner_diameter of tube 2 ("middle") (1.1 mm)'),
    (("calibration", "alpha_offset"), [0.0, 0.0], False,
     "lab.toml: calibration.alpha_offset must have 3 entries (one per tube, innermost first), got 2"),
    (("calibration", "beta_offset"), [0.0, "1", 0.0], False,
     'lab.toml: calibration.beta_offset[1] must be a number, got "1" (a string)'),
    (("calibration", "rotation"), [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]], False,
     "lab.toml: calibration.rotation must be a proper rotation"),
    (("calibration", "translation"), [0.0, 0.0], False,
     "lab.toml: calibration.translation must have 3 entries (x, y, z [m]), got 2"),
    (("format",), None, True, "lab.toml: missing format (add format = 1"),
    (("format",), 2, False, "lab.toml: format must be 1 (the robot-file format this ctr_casadi reads), got 2"),
    (("tubes",), {"inner_diameter": 1.0}, False, "lab.toml: tubes must be an array of tables ([[tubes]]"),
    (("notes",), ["a"], False, 'lab.toml: notes must be a string, got ["a"] (an array)'),
])
def test_errors_name_the_file_the_tube_and_the_field(path, value, delete, expected):
    assert error_of(edited(path, value, delete)).startswith(expected)


def test_syntax_error_names_the_file_and_the_line(tmp_path):
    text = robot_to_toml(robot_from_toml(tomli_w.dumps(lab_document())))
    lines = text.splitlines()
    line = next(i for i, entry in enumerate(lines) if entry.startswith("precurvature"))
    lines[line] = "precurvature = = 10.0"
    path = tmp_path / "lab.toml"
    path.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: invalid TOML: .*\(at line {line + 1}, column \d+\)$"):
        cc.Robot.from_file(path)


def test_implausible_units_warn_with_the_file_and_the_tube():
    document = edited(("tubes", 2, "curved_length"), 50.0)  # mm typed where m is meant
    with pytest.warns(ImplausibleValueWarning) as caught:
        robot_from_toml(tomli_w.dumps(document), "lab.toml")
    assert {w.filename for w in caught} == {__file__}  # the warning points at the caller, not robot_file.py
    assert [str(w.message) for w in caught] == [
        "lab.toml: tube 3: curved_length = 50 m is implausible for a concentric tube (over 2 m): lengths are in metres"]


# --- public names --------------------------------------------------------------------------
def test_import_ctr_casadi_presets_is_the_description_module():
    sys.modules.pop("ctr_casadi.presets", None)
    module = importlib.import_module("ctr_casadi.presets")
    from ctr_casadi.presets import table2

    assert module is cc.presets is cc.description.presets
    assert table2() == cc.description.presets.table2()
    assert math.isclose(module.table5().tubes[0].outer_diameter, 0.515e-3)


def test_calibration_and_load_robot_are_top_level_names():
    assert cc.Calibration is Calibration and cc.load_robot is load_robot
    assert {"Calibration", "load_robot"} <= set(cc.__all__)


def test_the_documented_example_reads_and_the_python_block_runs(monkeypatch, capsys):
    page = (EXAMPLES.parents[1] / "docs" / "robot-file.md").read_text()
    (toml,) = re.findall(r"^```toml\n(.*?)^```", page, flags=re.S | re.M)
    robot = robot_from_toml(toml, "docs/robot-file.md")
    assert robot.n_tubes == 2 and robot.calibration == Calibration((0.0, 0.0), (0.0, 0.0), notes="what it was fitted to")
    (block,) = re.findall(r"^```python\n(.*?)^```", page, flags=re.S | re.M)
    monkeypatch.chdir(EXAMPLES.parents[1])
    exec(compile(block, "docs/robot-file.md", "exec"), {})
    assert capsys.readouterr().out.startswith("lab_2tube 2 ['inner', 'outer']\nThe three-tube simulation robot of Table 2")
