"""Robot files: a robot (its tubes, name, notes and calibration) as TOML, read and written exactly.

The format is docs/robot-file.md: ``format = 1``, optional ``name`` and ``notes``, one
``[[tubes]]`` table per tube, innermost first, with the field names of ``Tube`` in SI units, and
an optional ``[calibration]`` table with the fields of ``Calibration``. Floats are written by
tomli_w with their shortest round-trip ``repr``, so ``Robot.from_file(path)`` after
``robot.to_file(path)`` gives back ``robot`` bit for bit.

Every error is a one-line ``ValueError`` that names the file, the tube and the field, with the
rule it breaks (``Tube``'s and ``Calibration``'s own messages, prefixed). Tubes are numbered 1, 2,
... innermost first in these messages, as a lab counts them: Python's ``robot.tubes[0]`` is
"tube 1". Unknown keys are errors with a did-you-mean, never ignored. A value ``Tube`` finds
implausible (a diameter in mm, a modulus in GPa) warns as there, with the file and tube named.

``Robot.from_file`` and ``Robot.to_file`` are this module's ``read_robot`` and ``write_robot``,
attached to ``Robot`` at the end of this module: robot.py cannot import this module (it builds
Robots, and tests/test_architecture.py counts a function-local import as an import cycle).
``ctr_casadi`` imports this module, so the methods exist whenever ``Robot`` does.
"""

from __future__ import annotations

import dataclasses
import datetime
import difflib
import json
import os
import sys
import tomllib
import warnings
from pathlib import Path
from typing import NoReturn

import tomli_w

from . import presets
from .calibration import Calibration
from .robot import TUBE_PARAMETERS, ImplausibleValueWarning, Robot, Tube, mm

FORMAT = 1
"""The version of the robot-file format this module reads and writes (the ``format`` key)."""

HEADER = "# A ctr_casadi robot file (docs/robot-file.md): SI units (m, 1/m, Pa, kg/m^3), tubes innermost first.\n\n"
"""The comment ``write_robot`` puts above the TOML (tomli_w writes no comments)."""

TOP_KEYS = ("format", "name", "notes", "tubes", "calibration")
TUBE_KEYS = tuple(f.name for f in dataclasses.fields(Tube))
REQUIRED_TUBE_KEYS = tuple(f.name for f in dataclasses.fields(Tube) if f.default is dataclasses.MISSING)
CALIBRATION_KEYS = tuple(f.name for f in dataclasses.fields(Calibration))
REQUIRED_CALIBRATION_KEYS = tuple(f.name for f in dataclasses.fields(Calibration) if f.default is dataclasses.MISSING)

#: The unit of each numeric tube field in a robot file (SI, as everywhere in ctr_casadi).
UNITS = {"inner_diameter": "m", "outer_diameter": "m", "straight_length": "m", "curved_length": "m",
         "precurvature": "1/m", "youngs_modulus": "Pa", "shear_modulus": "Pa", "density": "kg/m^3"}

_PAPER = ("Pourafzal, Talebi & Rabenorosoa,\n"
          "Piecewise Constant Strain Kinematic Model of Externally Loaded Concentric Tube Robots")
_SI = "The paper gives mm and GPa; these are its values in SI units, as ctr_casadi.presets.{}() gives them.\n"

#: The presets ``load_robot`` knows by name: (the preset's function, the notes of its robot file).
PRESETS = {
    "table2": (presets.table2, f"The three-tube simulation robot of Table 2 of {_PAPER}.\n" + _SI.format("table2")),
    "table5": (presets.table5, f"The two-tube experimental robot of Table 5 of {_PAPER}.\n" + _SI.format("table5")
               + "Table 5's row 'Shear Modulus (J)' is G.\n"),
}


# --- reading -------------------------------------------------------------------------------
def read_robot(path: str | os.PathLike) -> Robot:
    """The robot of the TOML robot file at ``path`` (docs/robot-file.md); ``Robot.from_file``."""
    source = os.fspath(path)
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise ValueError(f"robot file {source} does not exist") from None
    except IsADirectoryError:
        raise ValueError(f"robot file {source} is a directory, not a file") from None
    except OSError as error:
        raise ValueError(f"robot file {source} cannot be read: {error.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{source}: not UTF-8 text (byte {error.start}); a TOML file is UTF-8") from None
    return robot_from_toml(text, source)


def robot_from_toml(text: str, source: str = "<robot file>") -> Robot:
    """The robot of robot-file text; ``source`` names it in error messages."""
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{source}: invalid TOML: {error}") from None
    return robot_from_document(document, source)


def robot_from_document(document: dict, source: str = "<robot file>") -> Robot:
    """The robot of a parsed robot file (a dict as ``tomllib`` returns it)."""
    _check_keys(source, document, TOP_KEYS, "the top level")
    if "format" not in document:
        _fail(source, f"missing format (add format = {FORMAT}, the version of the robot-file format)")
    version = document["format"]
    if isinstance(version, bool) or not isinstance(version, int) or version != FORMAT:
        _fail(source, f"format must be {FORMAT} (the robot-file format this ctr_casadi reads), got {_show(version)}")
    name = _text(source, "name", document.get("name", ""))
    notes = _text(source, "notes", document.get("notes", ""))
    tubes = _tubes(source, document)
    calibration = _calibration(source, document["calibration"], len(tubes)) if "calibration" in document else None
    try:
        return Robot(tubes, name=name, notes=notes, calibration=calibration)
    except ValueError as error:
        _fail(source, str(error))


def _tubes(source: str, document: dict) -> tuple[Tube, ...]:
    if "tubes" not in document:
        _fail(source, "missing [[tubes]]: one [[tubes]] table per tube, innermost first")
    tables = document["tubes"]
    if not isinstance(tables, list) or not all(isinstance(table, dict) for table in tables):
        _fail(source, f"tubes must be an array of tables ([[tubes]], one per tube, innermost first), got {_kind(tables)}")
    if not tables:
        _fail(source, "tubes must list at least one tube")
    tubes = tuple(_tube(source, k, table) for k, table in enumerate(tables))
    for k in range(len(tubes) - 1):
        inner, outer = tubes[k], tubes[k + 1]
        if inner.outer_diameter >= outer.inner_diameter:
            _fail(source, f"{_label(k, inner.name)} and {_label(k + 1, outer.name)} do not nest: the outer_diameter of "
                          f"{_label(k, inner.name)} ({mm(inner.outer_diameter)}) must be < the inner_diameter of "
                          f"{_label(k + 1, outer.name)} ({mm(outer.inner_diameter)}); tubes are listed innermost first")
    return tubes


def _tube(source: str, k: int, table: dict) -> Tube:
    name = table.get("name", "")
    where = f"{source}: {_label(k, name if isinstance(name, str) else '')}"
    _check_keys(where, table, TUBE_KEYS, "a tube")
    missing = [key for key in REQUIRED_TUBE_KEYS if key not in table]
    if missing:
        _fail(where, f"missing {', '.join(missing)} (a tube needs {', '.join(REQUIRED_TUBE_KEYS)}; "
                     f"density and name are optional)")
    name = _text(where, "name", name)
    values = {key: _number(where, key, table[key], UNITS[key]) for key in TUBE_PARAMETERS if key in table}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            tube = Tube(**values, name=name)
        except ValueError as error:
            _fail(where, str(error))
    for warning in caught:
        message = f"{where}: {warning.message}" if issubclass(warning.category, ImplausibleValueWarning) else warning.message
        warnings.warn(message, warning.category, stacklevel=_caller_level())
    return tube


def _calibration(source: str, table, n_tubes: int) -> Calibration:
    if not isinstance(table, dict):
        _fail(source, f"calibration must be a table ([calibration]), got {_kind(table)}")
    _check_keys(f"{source}: [calibration]", table, CALIBRATION_KEYS, "[calibration]")
    missing = [key for key in REQUIRED_CALIBRATION_KEYS if key not in table]
    if missing:
        _fail(source, f"[calibration]: missing {', '.join(missing)} (one offset per tube, innermost first)")
    values = {key: _numbers(source, f"calibration.{key}", table[key], n_tubes, "one per tube, innermost first")
              for key in ("alpha_offset", "beta_offset")}
    if "rotation" in table:
        rows = table["rotation"]
        if not isinstance(rows, list) or len(rows) != 3:
            _fail(source, f"calibration.rotation must be 3 rows of 3 numbers (R row by row), got {_show(rows)}")
        values["rotation"] = tuple(_numbers(source, f"calibration.rotation[{i}]", row, 3, f"row {i} of R")
                                   for i, row in enumerate(rows))
    if "translation" in table:
        values["translation"] = _numbers(source, "calibration.translation", table["translation"], 3, "x, y, z [m]")
    if "notes" in table:
        values["notes"] = _text(source, "calibration.notes", table["notes"])
    for key in ("rotation_lag", "translation_lag"):
        if key in table:
            values[key] = _numbers(source, f"calibration.{key}", table[key], n_tubes, "one per tube, innermost first")
    for key in ("rotation_dead_band", "translation_dead_band"):
        if key in table:
            values[key] = _number(source, f"calibration.{key}", table[key], "rad" if key.startswith("rotation") else "m")
    try:
        return Calibration(**values)
    except ValueError as error:
        _fail(source, str(error))


def _check_keys(where: str, table: dict, allowed: tuple[str, ...], what: str) -> None:
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f' (did you mean "{close[0]}"?)' if close else ""
            if what == "the top level" and not close:
                nested = ((difflib.get_close_matches(key, keys, n=1, cutoff=0.8), place) for keys, place in _NESTED_KEYS)
                hint = next((f' (did you mean "{match[0]}" in {place}?)' for match, place in nested if match), "")
            _fail(where, f'unknown key "{key}"{hint}; the keys of {what} are {", ".join(allowed)}')


_NESTED_KEYS = ((TUBE_KEYS, "each [[tubes]] table"), (CALIBRATION_KEYS, "the [calibration] table"))


def _caller_level() -> int:
    """The ``stacklevel`` of a warning from this module that points at the first caller outside it."""
    frame, level = sys._getframe(1), 1
    while frame is not None and frame.f_code.co_filename == __file__:
        frame, level = frame.f_back, level + 1
    return level


def _number(where: str, key: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(where, f"{key} must be a number [{unit}], got {_show(value)} ({_kind(value)})")
    return _float(where, key, value)


def _float(where: str, key: str, value: int | float) -> float:
    try:
        return float(value)
    except OverflowError:  # a TOML integer beyond the float range
        _fail(where, f"{key} must be a finite number, got an integer of {len(str(value))} digits")


def _numbers(where: str, key: str, value, length: int, meaning: str) -> tuple[float, ...]:
    if not isinstance(value, list):
        _fail(where, f"{key} must be an array of {length} numbers ({meaning}), got {_show(value)} ({_kind(value)})")
    if len(value) != length:
        _fail(where, f"{key} must have {length} entries ({meaning}), got {len(value)}")
    for i, item in enumerate(value):
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            _fail(where, f"{key}[{i}] must be a number, got {_show(item)} ({_kind(item)})")
    return tuple(_float(where, f"{key}[{i}]", item) for i, item in enumerate(value))


def _text(where: str, key: str, value) -> str:
    if not isinstance(value, str):
        _fail(where, f"{key} must be a string, got {_show(value)} ({_kind(value)})")
    return value


def _label(k: int, name: str) -> str:
    """Tube ``k`` (0-based) as a file's messages name it: 1-based, with its name if it has one."""
    return f"tube {k + 1} ({json.dumps(name, ensure_ascii=False)})" if name else f"tube {k + 1}"


def _kind(value) -> str:
    kinds = ((bool, "a boolean"), (str, "a string"), ((int, float), "a number"), (list, "an array"),
             (dict, "a table"), ((datetime.date, datetime.time), "a date or time"))
    return next((kind for types, kind in kinds if isinstance(value, types)), type(value).__name__)


def _show(value) -> str:
    """A value as TOML-like text for a message, cut to 40 characters."""
    text = json.dumps(value, default=str)
    return text if len(text) <= 40 else text[:37] + "..."


def _fail(where: str, message: str) -> NoReturn:
    raise ValueError(f"{where}: {message}")


# --- writing -------------------------------------------------------------------------------
def robot_document(robot: Robot) -> dict:
    """The robot as the dict a robot file holds (empty names and notes left out)."""
    document = {"format": FORMAT}
    for key in ("name", "notes"):
        if getattr(robot, key):
            document[key] = getattr(robot, key)
    document["tubes"] = [_tube_table(tube) for tube in robot.tubes]
    if robot.calibration is not None:
        calibration = robot.calibration
        table = {
            "alpha_offset": [float(v) for v in calibration.alpha_offset],
            "beta_offset": [float(v) for v in calibration.beta_offset],
            "rotation": [[float(v) for v in row] for row in calibration.rotation],
            "translation": [float(v) for v in calibration.translation],
        }
        if calibration.has_lag:
            table["rotation_lag"] = [float(v) for v in calibration.rotation_lag]
            table["translation_lag"] = [float(v) for v in calibration.translation_lag]
            table["rotation_dead_band"] = float(calibration.rotation_dead_band)
            table["translation_dead_band"] = float(calibration.translation_dead_band)
        if calibration.notes:
            table["notes"] = calibration.notes
        document["calibration"] = table
    return document


def _tube_table(tube: Tube) -> dict:
    table = {"name": tube.name} if tube.name else {}
    table.update((key, float(getattr(tube, key))) for key in TUBE_PARAMETERS)
    return table


def robot_to_toml(robot: Robot) -> str:
    """The text of ``robot``'s robot file. Strings with a newline are written as multi-line
    strings, unless some string holds a carriage return (tomli_w's multi-line strings turn
    CR LF into LF, which would not read back exactly)."""
    document = robot_document(robot)
    strings = [robot.name, robot.notes, *(tube.name for tube in robot.tubes)]
    if robot.calibration is not None:
        strings.append(robot.calibration.notes)
    multiline = not any("\r" in text for text in strings)
    return HEADER + tomli_w.dumps(document, multiline_strings=multiline)


def write_robot(robot: Robot, path: str | os.PathLike) -> Path:
    """Write ``robot`` to the TOML robot file ``path`` (overwritten); ``robot.to_file(path)``.
    Returns the path."""
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
    path = Path(path)
    path.write_bytes(robot_to_toml(robot).encode("utf-8"))
    return path


# --- presets and robot specs -----------------------------------------------------------------
def preset_robot(name: str) -> Robot:
    """The preset ``name`` ('table2', 'table5') with its name and notes, as its robot file holds it."""
    if name not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {name!r}")
    build, notes = PRESETS[name]
    return dataclasses.replace(build(), name=name, notes=notes)


def write_preset_files(directory: str | os.PathLike) -> list[Path]:
    """Write every preset's robot file, ``<directory>/<name>.toml`` (examples/robots/ holds them).
    Returns the paths written."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"directory {os.fspath(directory)} does not exist or is not a directory")
    return [write_robot(preset_robot(name), directory / f"{name}.toml") for name in PRESETS]


def load_robot(spec: str | os.PathLike) -> Robot:
    """The robot a user names: a preset name ('table2', 'table5') or the path of a .toml robot
    file. A missing file, or a name that is neither, is a ``ValueError`` that names it."""
    if isinstance(spec, os.PathLike):
        spec = os.fspath(spec)
    if not isinstance(spec, str):
        raise ValueError(f"robot must be a preset name ({', '.join(PRESETS)}) or a .toml robot file, got {spec!r}")
    if spec in PRESETS:
        return preset_robot(spec)
    if spec.lower().endswith(".toml"):
        return read_robot(spec)
    close = difflib.get_close_matches(spec, PRESETS, n=1)
    hint = f' (did you mean "{close[0]}"?)' if close else ""
    raise ValueError(f"robot {spec!r} is neither a preset ({', '.join(PRESETS)}){hint} nor a robot file "
                     f"(a path ending in .toml)")


Robot.from_file = staticmethod(read_robot)
Robot.to_file = write_robot
