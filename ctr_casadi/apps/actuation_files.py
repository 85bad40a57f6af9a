"""Actuator paths in CSV files: the input of ``ctr-casadi path --actuations FILE.csv``.

The input format
----------------
A header and one row per step, in the order the path is followed::

    alpha_1,alpha_2,beta_1,beta_2
    0,0,0.195,0.115
    0.01,0,0.194,0.115

The header is exactly ``alpha_1 .. alpha_n, beta_1 .. beta_n`` for a robot of n tubes, numbered
as in the paper (1 = the innermost tube); alpha in rad, beta in m (SI, docs/conventions.md).
Blank lines are skipped; a UTF-8 byte-order mark (a spreadsheet's export) is accepted. Every error
is one line ``<file>: line L: ...`` where L is the line number an editor shows (the header is
line 1, the first step line 2), and names the column or the rule.

Not the result format
---------------------
``PathResult.write_csv`` (``ctr-casadi path --csv``) writes a *result*: ``step, path_s,
alpha_0 .. alpha_{n-1}, beta_0 .. beta_{n-1}`` (0-based, the Python tube index), then the tip and
the solver's columns. Given as ``--actuations`` it is refused with a message that says so.
"""

from __future__ import annotations

import csv
import math
import os
import warnings

import numpy as np

from ..description.robot import Actuation, ImplausibleValueWarning, Robot
from .paths import warn_implausible_rows


def actuation_header(n_tubes: int) -> list[str]:
    """The header of an actuation file for ``n_tubes`` tubes: alpha_1 .. alpha_n, beta_1 .. beta_n."""
    return [f"alpha_{i}" for i in range(1, n_tubes + 1)] + [f"beta_{i}" for i in range(1, n_tubes + 1)]


def write_actuations_csv(path, actuations, n_tubes: int | None = None) -> None:
    """Write a (K, 2n) array [alpha | beta] (or a sequence of ``Actuation``) in the input format."""
    rows = np.array([a.q if isinstance(a, Actuation) else np.asarray(a, dtype=float) for a in actuations])
    n = rows.shape[1] // 2 if n_tubes is None else n_tubes
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(actuation_header(n))
        writer.writerows([[repr(float(v)) for v in row] for row in rows])


def read_actuations_csv(path, robot: Robot) -> np.ndarray:
    """The (K, 2n) array [alpha | beta] of an actuation file (module docstring), every row checked
    by ``Actuation.validate_for`` against ``robot``. Raises ``ValueError`` naming the file, the
    line and the column or rule; rows whose values suggest the wrong unit give one warning."""
    name = str(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            reader = csv.reader(handle)
            lines = [(reader.line_num, row) for row in reader if _filled(row)]
    except FileNotFoundError:
        raise ValueError(f"{path}: no such actuation file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise ValueError(f"{name}: cannot read the actuation file ({error})") from None
    n = robot.n_tubes
    if not lines:
        raise ValueError(f"{name}: empty file, expected the header {','.join(actuation_header(n))}")
    _check_header(name, lines[0], n)
    if len(lines) == 1:
        raise ValueError(f"{name}: no steps after the header (one row per step expected)")
    step_lines = [line for line, _ in lines[1:]]
    Q = np.array([_numbers(name, line, row, n) for line, row in lines[1:]])
    for line, q in zip(step_lines, Q):
        try:
            _quiet_actuation(q).validate_for(robot)
        except ValueError as error:
            raise ValueError(f"{name}: line {line}: {error} (index 0 = the innermost tube, columns *_1)") from None
    warn_implausible_rows(Q, n, lambda k: f"{name}: line {step_lines[k]}")
    return Q


def _filled(row: list[str]) -> bool:
    return any(cell.strip() for cell in row)


def _check_header(name: str, first: tuple[int, list[str]], n: int) -> None:
    line, row = first
    got = [cell.strip() for cell in row]
    expected = actuation_header(n)
    if got == expected:
        return
    if got[:2] == ["step", "path_s"]:
        raise ValueError(f"{name}: line {line}: this is a path result (written by ctr-casadi path --csv, columns "
                         f"step, path_s, alpha_0, ...), not an actuation file: expected the header "
                         f"{','.join(expected)}")
    tubes = f" (a file for {len(got) // 2} tubes)" if _is_header(got) else ""
    raise ValueError(f"{name}: line {line}: expected the header {','.join(expected)} (the robot has {n} tubes), "
                     f"got {','.join(got)}{tubes}")


def _is_header(cells: list[str]) -> bool:
    half = len(cells) // 2
    return len(cells) % 2 == 0 and half > 0 and cells == actuation_header(half)


def _numbers(name: str, line: int, row: list[str], n: int) -> list[float]:
    header = actuation_header(n)
    if len(row) < 2 * n:
        raise ValueError(f"{name}: line {line}: too few columns: expected {2 * n} ({header[0]} .. {header[-1]}), "
                         f"got {len(row)}")
    if len(row) > 2 * n and any(cell.strip() for cell in row[2 * n:]):
        raise ValueError(f"{name}: line {line}: too many columns: expected {2 * n}, got {len(row)}")
    values = []
    for column, cell in zip(header, row):
        try:
            value = float(cell)
        except ValueError:
            raise ValueError(f"{name}: line {line}: column {column}: expected a number, got {cell.strip()!r}") from None
        if not math.isfinite(value):
            raise ValueError(f"{name}: line {line}: column {column}: expected a finite number, got {cell.strip()!r}")
        values.append(value)
    return values


def _quiet_actuation(q) -> Actuation:
    """``Actuation.from_q`` without its unit warning (``read_actuations_csv`` gives one per file)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImplausibleValueWarning)
        return Actuation.from_q(q)
