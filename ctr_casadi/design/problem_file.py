"""The TOML problem file of ``ctr-casadi design`` (docs/design.md): the robot (a preset name or a
robot file, relative to the problem file), the targets (inline or a CSV file), the free
parameters and their bounds, the load, the corridor and the settings, all SI. Read with
``tomllib``; every unknown key is a ``ValueError`` naming it (with the closest known key), every
bad value one naming the field and the rule.
"""

from __future__ import annotations

import csv
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..codegen.functions import BACKENDS, FunctionBuildSettings
from ..description.loads import Loads
from ..description.robot import Robot
from ..description.robot_file import load_robot
from .corridor import Corridor
from .parameters import suggestion
from .problem import check_targets
from .settings import DesignSettings

TOP_KEYS = ("robot", "targets", "free", "bounds", "load", "corridor", "settings")
LOAD_KEYS = ("tip_forces", "tip_moment", "point_forces", "distributed_force", "gravity")
CORRIDOR_KEYS = ("centerline", "file", "radius", "clearance", "open_exit", "margin")
SETTINGS_KEYS = tuple(f.name for f in fields(DesignSettings) if f.name != "build") + ("backend",)


@dataclass(frozen=True)
class DesignProblemFile:
    """The contents of a problem file: the arguments of ``cc.design.optimize``."""

    robot: Robot
    targets: np.ndarray
    free: tuple[str, ...]
    bounds: dict
    loads: Loads | None
    corridor: Corridor | None
    settings: DesignSettings

    def arguments(self) -> dict:
        return {"robot": self.robot, "targets": self.targets, "free": self.free, "bounds": self.bounds,
                "loads": self.loads, "corridor": self.corridor, "settings": self.settings}


def _check_keys(table: dict, allowed, where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ValueError(f"{where}: unknown key {key!r}{suggestion(key, allowed)} (keys: {', '.join(allowed)})")


def _table(data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ValueError(f"{key} must be a table ([{key}]), got {value!r}")
    return value


def read_targets_csv(path: Path) -> np.ndarray:
    """(K, 3) targets [m] of a CSV file with the header x, y, z and one row per target."""
    try:
        with open(path, newline="") as handle:
            rows = [row for row in csv.reader(handle) if any(cell.strip() for cell in row)]
    except OSError as error:
        raise ValueError(f"targets: cannot read {str(path)!r} ({error.strerror})") from None
    if not rows or [cell.strip() for cell in rows[0]] != ["x", "y", "z"]:
        raise ValueError(f"targets: {str(path)!r} must start with the header x,y,z (metres)")
    try:
        return check_targets([[float(cell) for cell in row] for row in rows[1:]])
    except ValueError as error:
        raise ValueError(f"targets in {str(path)!r}: {error}") from None


def _targets(value, folder: Path) -> np.ndarray:
    if isinstance(value, str):
        return read_targets_csv(folder / value)
    return check_targets(value)


def _corridor(table: dict, folder: Path) -> Corridor | None:
    """[corridor]: centerline = [[x, y, z], ...] or file = "a CSV relative to the problem file"
    (header x,y,z[,radius]), radius (one number or one per point), clearance, open_exit, margin."""
    _check_keys(table, CORRIDOR_KEYS, "[corridor]")
    if not table:
        return None
    options = {k: v for k, v in table.items() if k not in ("centerline", "file", "radius")}
    if ("centerline" in table) == ("file" in table):
        raise ValueError("[corridor] needs exactly one of centerline (inline points) and file (a CSV)")
    try:
        if "file" in table:
            if not isinstance(table["file"], str):
                raise ValueError(f"file must be a path (string), got {table['file']!r}")
            return Corridor.from_csv(folder / table["file"], table.get("radius"), **options)
        if "radius" not in table:
            raise ValueError("radius is required")
        return Corridor.from_polyline(table["centerline"], table["radius"], **options)
    except ValueError as error:
        raise ValueError(f"[corridor] {error}") from None


def _loads(table: dict) -> Loads | None:
    _check_keys(table, LOAD_KEYS, "[load]")
    if not table:
        return None
    arguments = dict(table)
    if "tip_forces" in arguments:  # {"0" = [fx, fy, fz]}: TOML keys are strings
        forces = arguments["tip_forces"]
        if not isinstance(forces, dict):
            raise ValueError(f"[load] tip_forces must be a table of tube index -> [fx, fy, fz], got {forces!r}")
        try:
            arguments["tip_forces"] = {int(k): tuple(v) for k, v in forces.items()}
        except (TypeError, ValueError):
            raise ValueError(f"[load] tip_forces keys must be tube indices (\"0\", \"1\", ...), got {list(forces)}") from None
    if "point_forces" in arguments:  # [[s, fx, fy, fz], ...]
        try:
            arguments["point_forces"] = [(row[0], tuple(row[1:])) for row in arguments["point_forces"]]
        except (TypeError, IndexError):
            raise ValueError("[load] point_forces must be a list of [s, fx, fy, fz]") from None
    return Loads(**arguments)


def _settings(table: dict) -> DesignSettings:
    _check_keys(table, SETTINGS_KEYS, "[settings]")
    arguments = dict(table)
    backend = arguments.pop("backend", "auto")
    if backend not in BACKENDS:
        raise ValueError(f"[settings] backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    try:
        return DesignSettings(**arguments, build=FunctionBuildSettings(backend=backend))
    except ValueError as error:
        raise ValueError(f"[settings] {error}") from None


def read_problem(path) -> DesignProblemFile:
    """The problem file at ``path`` (module docstring)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as error:
        raise ValueError(f"problem file {str(path)!r}: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"problem file {str(path)!r} is not valid TOML: {error}") from None
    _check_keys(data, TOP_KEYS, str(path))
    for key in ("robot", "targets", "free"):
        if key not in data:
            raise ValueError(f"{path}: {key} is required")
    folder = path.parent
    robot_spec = data["robot"]
    if isinstance(robot_spec, str) and robot_spec.lower().endswith(".toml"):
        robot_spec = str(folder / robot_spec)
    free = data["free"]
    if not isinstance(free, list) or not all(isinstance(entry, str) for entry in free):
        raise ValueError(f"free must be a list of parameter names, got {free!r}")
    return DesignProblemFile(robot=load_robot(robot_spec), targets=_targets(data["targets"], folder), free=tuple(free),
                             bounds=_table(data, "bounds"), loads=_loads(_table(data, "load")),
                             corridor=_corridor(_table(data, "corridor"), folder),
                             settings=_settings(_table(data, "settings")))
