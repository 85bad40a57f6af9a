"""Helpers shared by the studies: command-line arguments, output folders, tables, progress bars,
random configurations and the accuracy metric.

Every study is ``studies/<name>/run.py`` with ``main(argv=None)``; run it from the repository root
as ``python -m studies.<name>.run [--quick] [--output DIR]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

import ctr_casadi as cc
from ctr_casadi.description.robot import invalid_actuations
from tqdm import tqdm

STUDIES_DIR = Path(__file__).resolve().parent


def parse_arguments(name: str, description: str, argv=None, extra=None) -> argparse.Namespace:
    """The arguments every study takes (``--quick``, ``--output``, ``--seed``) plus ``extra``,
    a callable that adds study-specific ones to the parser."""
    parser = argparse.ArgumentParser(prog=f"python -m studies.{name}.run", description=description)
    parser.add_argument("--quick", action="store_true", help="small version of the study (used by the test suite)")
    parser.add_argument(
        "--output", type=Path, default=STUDIES_DIR / name / "output",
        help=f"folder for the tables (CSV, Markdown) and figures (PNG) (default: studies/{name}/output)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random configurations")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    if extra is not None:
        extra(parser)
    args = parser.parse_args(argv)
    args.output = Path(args.output)
    args.output.mkdir(parents=True, exist_ok=True)
    return args


class Progress:
    """A progress bar on stderr (tqdm), or nothing when disabled."""

    def __init__(self, total: int, label: str, enabled: bool = True):
        self.done = 0
        self.bar = tqdm(total=total, desc=label, file=sys.stderr, disable=not enabled)

    def step(self, note: str = "") -> None:
        self.done += 1
        self.bar.update(1)
        if note:
            self.bar.set_postfix_str(note)
        if self.done >= self.bar.total:
            self.bar.close()


def _cell(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isnan(value):
            return "nan"
        if value == 0.0:
            return "0"
        magnitude = abs(value)
        if magnitude >= 1e4 or magnitude < 1e-3:
            return f"{value:.3g}"
        return f"{value:.4g}"
    return str(value)


def write_table(rows: Sequence[dict], path_stem: Path, columns: Sequence[str] | None = None,
                title: str | None = None) -> tuple[Path, Path]:
    """Write ``rows`` (dicts) as ``<stem>.csv`` (full precision) and ``<stem>.md`` (rounded)."""
    path_stem = Path(path_stem)
    if columns is None:
        columns = []
        for row in rows:
            columns += [key for key in row if key not in columns and not str(key).startswith("_")]
    columns = list(columns)
    csv_path, md_path = path_stem.with_suffix(".csv"), path_stem.with_suffix(".md")
    with open(csv_path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({key: row.get(key, "") for key in columns})
    lines = [] if title is None else [f"**{title}**", ""]
    lines.append("| " + " | ".join(columns) + " |")
    lines.append("|" + "---|" * len(columns))
    for row in rows:
        lines.append("| " + " | ".join(_cell(row.get(key, "")) for key in columns) + " |")
    md_path.write_text("\n".join(lines) + "\n")
    print(f"wrote {csv_path} and {md_path.name}")
    return csv_path, md_path


def write_summary(folder: Path, summary: dict, default=str) -> Path:
    """``summary.json`` in ``folder``; prints where the study's outputs are."""
    path = Path(folder) / "summary.json"
    path.write_text(json.dumps(summary, indent=2, default=default))
    print(f"wrote {path}; all outputs of this run are in {Path(folder).resolve()}")
    return path


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV written by ``write_table`` (values as strings)."""
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def tip_error_percent(solution: cc.Solution, reference: cc.Solution) -> float:
    """J_e (paper eq. 37) in % of the exposed length l_1 (docs/conventions.md)."""
    return 100.0 * reference.tip_error(solution) if reference.arc_length.size else float("nan")


#: Exposed lengths l_i = L_i - beta_i of the random Table 2 configurations [m] (rows: tubes 1..3).
TABLE2_EXPOSED_RANGES = np.array([[0.090, 0.160], [0.060, 0.110], [0.030, 0.070]])


def random_table2_actuations(count: int, seed: int = 0) -> np.ndarray:
    """``count`` random valid actuations of the Table 2 robot as one (count, 6) array
    [alpha | beta], drawn and checked as arrays (no ``Actuation`` objects).

    The paper does not give its 50 configurations: alpha_i uniform in [-pi, pi], and the
    exposed lengths l_i = L_i - beta_i uniform in l_1 in [90, 160] mm, l_2 in [60, 110] mm,
    l_3 in [30, 70] mm, redrawn until the ordering rules of docs/conventions.md hold (beta ordering,
    tip ordering, beta >= 0). Each attempt takes 6 numbers of one numpy Generator (3 lengths, then
    3 angles); attempts drawn past the count-th valid one do not change the rows returned.
    """
    robot = cc.presets.table2()
    lengths = np.array([tube.length for tube in robot.tubes])
    low, high = TABLE2_EXPOSED_RANGES[:, 0], TABLE2_EXPOSED_RANGES[:, 1]
    rng = np.random.default_rng(seed)
    blocks, have = [], 0
    while have < count:
        # About a fifth of the attempts are valid; blocks of at most 2^16 attempts stay in cache.
        u = rng.random((min(5 * (count - have) + 64, 1 << 16), 6))
        Q = np.hstack([-np.pi + (np.pi - -np.pi) * u[:, 3:], lengths - (low + (high - low) * u[:, :3])])
        Q = Q[~invalid_actuations(Q, robot)]
        blocks.append(Q)
        have += len(Q)
    return np.ascontiguousarray(np.vstack(blocks)[:count]) if blocks else np.zeros((0, 6))


def random_table2_configurations(count: int, seed: int = 0) -> list[cc.Actuation]:
    """The configurations of ``random_table2_actuations`` as ``Actuation`` objects."""
    return [cc.Actuation.from_q(q) for q in random_table2_actuations(count, seed)]


def box_plot(groups: dict, path: Path, ylabel: str, title: str, reference_lines: dict | None = None,
             log_scale: bool = False) -> Path:
    """Box plots of ``groups`` {label: values}; ``reference_lines`` {label: value} drawn dashed.
    Long or many labels are slanted so that they never run together."""
    from ctr_casadi.apps.figures import new_figure, save_figure, wrap_title

    labels = list(groups)
    values = [np.asarray(groups[k], dtype=float) for k in labels]
    fig = new_figure(max(5.0, 0.75 * len(labels) + 2.5), 4.5)
    ax = fig.add_subplot()
    ax.boxplot(values)
    slanted = len(labels) > 4 or max(len(str(label)) for label in labels) > 10
    # n under each box: the values actually drawn (a solve that did not converge is left out)
    ticks = [f"{label} (n={len(v)})" if slanted else f"{label}\n(n={len(v)})" for label, v in zip(labels, values)]
    ax.set_xticks(range(1, len(labels) + 1), ticks, rotation=35 if slanted else 0,
                  ha="right" if slanted else "center", fontsize=8)
    for k, (label, value) in enumerate((reference_lines or {}).items()):
        ax.axhline(value, linestyle="--", color=f"C{k + 1}", label=label)
    if reference_lines:
        ax.legend(fontsize=8)
    if log_scale:
        ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.set_title(wrap_title(title, 70), fontsize=10)
    ax.grid(True, alpha=0.3)
    save_figure(fig, path)
    print(f"wrote {path}")
    return Path(path)


def environment_note() -> str:
    """One line describing where the numbers were measured."""
    import platform

    import casadi as ca

    return f"python {platform.python_version()}, casadi {ca.__version__}, {os.cpu_count()} CPUs, {platform.machine()}"


def compare_to_reference(models: dict, reference, configurations, loads, progress: Progress | None = None,
                         robot=None) -> list[dict]:
    """Cold-solve every configuration with ``reference`` and with every model in ``models``
    ({label: model}); one row per (configuration, model): J_e against the reference [%],
    solve time [s], iterations, convergence."""
    rows = []
    for k, actuation in enumerate(configurations):
        ref = reference.solve(actuation, loads, robot=robot)
        rows.append({"configuration": k, "model": "reference", "converged": ref.converged,
                     "solve_time_s": ref.solve_time_s, "iterations": ref.iterations, "je_percent": 0.0,
                     "strategy": ref.strategy})
        for label, model in models.items():
            sol = model.solve(actuation, loads, robot=robot)
            rows.append({
                "configuration": k, "model": label, "converged": sol.converged and ref.converged,
                "solve_time_s": sol.solve_time_s, "iterations": sol.iterations,
                "je_percent": tip_error_percent(sol, ref) if ref.converged else float("nan"),
                "strategy": sol.strategy,
            })
        if progress is not None:
            progress.step()
    return rows


def summarize(rows: Sequence[dict], key: str, by: Sequence[str]) -> list[dict]:
    """Mean / median / max of ``key`` per group of the ``by`` columns (converged rows only)."""
    groups: dict = {}
    for row in rows:
        if not row.get("converged", True):
            continue
        groups.setdefault(tuple(row[b] for b in by), []).append(float(row[key]))
    out = []
    for group, values in groups.items():
        values = np.asarray(values)
        entry = dict(zip(by, group))
        entry.update({"count": values.size, f"mean_{key}": values.mean(), f"median_{key}": np.median(values),
                      f"max_{key}": values.max()})
        out.append(entry)
    return out


#: The distributed force of the paper's Fig. 6 is drawn, not given as a number: we use 1 N/m
#: along -y of the base frame over the exposed robot (0.1-0.16 N in total, like Table 3's forces).
DISTRIBUTED_FORCE = (0.0, -1.0, 0.0)


def paper_load_cases() -> dict:
    """{"point force": Table 3 forces, "distributed force": DISTRIBUTED_FORCE} (Table 2 robot)."""
    return {"point force": cc.presets.table3_loads(), "distributed force": cc.Loads(distributed_force=DISTRIBUTED_FORCE)}


def tip_weight(grams: float) -> cc.Loads:
    """A weight hanging at the robot tip: m g along -y (``cc.DEFAULT_GRAVITY``'s direction)."""
    g = np.asarray(cc.DEFAULT_GRAVITY)
    return cc.Loads(tip_forces={0: tuple(1e-3 * grams * g)})


def table6_configurations(stride: int) -> list[cc.Actuation]:
    """The configurations of the paper's four Table 6 paths (every ``stride``-th sample)."""
    configurations = []
    for path in (1, 2, 3, 4):
        configurations += cc.presets.table6_path(path, stride=stride)
    return configurations
