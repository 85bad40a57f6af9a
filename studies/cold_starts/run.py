"""Cold starts at scale: random valid configurations of the Table 2 and Table 5 robots under
random loads, solved cold in Python and in generated C (PCS order 2 and Cosserat), every failure
classified by status, every converged solve checked against the slow fine-step load path; and
random actuator walks under load checked against cold solves.

    python -m studies.cold_starts.run [--quick] [--count N] [--cosserat-count N] [--workers N]

Per robot: ``--count`` configurations for PCS (default 5000, quick 10) and ``--cosserat-count`` for
Cosserat (default: ``--count``; quick 3), the load cases of ``configurations.LOAD_CASES`` in turn.
"""

from __future__ import annotations

import csv
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import ctr_casadi as cc
from studies.common import Progress, environment_note, parse_arguments, read_csv, write_summary, write_table

from .checks import FINE_STEPS, check_configuration
from .configurations import configurations, study_robots
from .report import summary_rows
from .walks import check_walk

NAME = "cold_starts"
#: Configurations per work unit (one process call).
CHUNK = 25
_MODELS: dict = {}


def _arguments(parser) -> None:
    parser.add_argument("--count", type=int, default=None, help="PCS configurations per robot (default 5000, quick 10)")
    parser.add_argument("--cosserat-count", type=int, default=None, help="Cosserat configurations per robot (default --count, quick 3)")
    parser.add_argument("--cosserat-steps", type=int, default=40, help="Cosserat RK4 steps per segment")
    parser.add_argument("--fine-steps", type=int, default=FINE_STEPS, help="load increments of the fine load path")
    parser.add_argument("--walk-steps", type=int, default=None, help="steps of each random walk (default 1000, quick 100)")
    parser.add_argument("--walk-check-every", type=int, default=None, help="cold-solve check every N walk steps (default 5, quick 10)")
    parser.add_argument("--workers", type=int, default=1, help="processes (1: in this one)")
    parser.add_argument("--models", default="pcs,cosserat",
                        help="comma-separated models: cosserat, pcs (order 2, 5 pieces), pcs-ORDERxPIECES (e.g. "
                             "pcs-1x10), either PCS with -twin (coarse_twin=True)")
    parser.add_argument("--no-walks", action="store_true", help="skip the random actuator walks")
    parser.add_argument("--walks-only", action="store_true", help="only the random actuator walks")
    parser.add_argument("--summarize", type=Path, default=None,
                        help="no solves: the tables of a configurations CSV (e.g. a stopped run's configurations.partial.csv)")


def pcs_label(label: str) -> tuple[int, int, bool]:
    """(order, pieces per section, coarse twin) of a PCS model label: ``pcs`` (order 2, 5 pieces),
    ``pcs-ORDERxPIECES`` (e.g. ``pcs-1x10``, the paper's scheme of Table 4), and either with
    ``-twin`` (``coarse_twin=True``, opt-in)."""
    parts = label.split("-")
    twin = parts[-1] == "twin"
    middle = parts[1:-1] if twin else parts[1:]
    try:
        if parts[0] != "pcs" or len(middle) > 1:
            raise ValueError
        order, pieces = (int(v) for v in middle[0].split("x")) if middle else (2, 5)
        if order not in (1, 2, 4) or pieces < 1:
            raise ValueError
    except ValueError:
        raise SystemExit(f"a PCS model is pcs, pcs-ORDERxPIECES (order 1, 2 or 4, pieces >= 1) or either with -twin, "
                         f"got {label!r}") from None
    return order, pieces, twin


def model_pair(robot_label: str, model_label: str, cosserat_steps: int):
    """(model, generated library) of this process, built once."""
    key = (robot_label, model_label, cosserat_steps)
    if key not in _MODELS:
        robot = study_robots()[robot_label].robot
        if model_label.startswith("pcs"):
            order, pieces, twin = pcs_label(model_label)
            model = cc.PCSModel(robot, pieces_per_section=pieces, order=order, point_force_slots=0, coarse_twin=twin)
        else:
            model = cc.CosseratModel(robot, steps_per_segment=cosserat_steps, point_force_slots=0)
        _MODELS[key] = (model, cc.codegen.generate(model, with_jacobians=False))
    return _MODELS[key]


def run_chunk(robot_label: str, model_label: str, cosserat_steps: int, fine_steps: int, chunk: list) -> list:
    """Rows of ``check_configuration`` for ``chunk`` = [(index, actuation, load case, loads)]."""
    model, generated = model_pair(robot_label, model_label, cosserat_steps)
    rows = []
    for index, actuation, case, loads in chunk:
        row = {"robot": robot_label, "model": model_label, "configuration": index, "load_case": case}
        row.update(check_configuration(model, generated, actuation, loads, fine_steps))
        rows.append(row)
    return rows


def _units(args, counts: dict) -> list:
    """Work units, round-robin over (robot, model), so that a run stopped early has sampled each."""
    groups = []
    for robot_label, robot in study_robots().items():
        drawn = list(enumerate(configurations(robot, max(counts.values()), args.seed)))
        for model_label, count in counts.items():
            cases = [(k, *c) for k, c in drawn[:count]]
            groups.append([(robot_label, model_label, args.cosserat_steps, args.fine_steps, cases[i:i + CHUNK])
                           for i in range(0, len(cases), CHUNK)])
    return [group[k] for k in range(max(map(len, groups), default=0)) for group in groups if k < len(group)]


class PartialRows:
    """Every finished unit's rows appended to ``configurations.partial.csv`` at once (a run stopped
    early still leaves its rows; ``--summarize`` makes the tables from them)."""

    def __init__(self, path):
        self.path, self.writer, self.handle = path, None, None

    def add(self, rows: list) -> None:
        if not rows:
            return
        if self.writer is None:
            self.handle = open(self.path, "w", newline="")
            self.writer = csv.DictWriter(self.handle, fieldnames=list(rows[0]))
            self.writer.writeheader()
        self.writer.writerows(rows)
        self.handle.flush()

    def close(self) -> None:
        if self.handle is not None:
            self.handle.close()


def solve_all(args, counts: dict) -> list:
    """Every configuration's row, in work units of ``CHUNK`` (on ``args.workers`` processes)."""
    units = _units(args, counts)
    progress = Progress(len(units), "cold starts", not args.no_progress)
    partial = PartialRows(args.output / "configurations.partial.csv")
    rows = []
    try:
        if args.workers <= 1:
            results = (run_chunk(*unit) for unit in units)
        else:
            pool = ProcessPoolExecutor(args.workers)
            results = pool.map(run_chunk, *zip(*units))
        for unit_rows in results:
            rows += unit_rows
            partial.add(unit_rows)
            progress.step(f"{unit_rows[0]['robot']} {unit_rows[0]['model']}" if unit_rows else "")
    finally:
        partial.close()
        if args.workers > 1:
            pool.shutdown()
    return rows


def rows_from_csv(path) -> list:
    """Rows of a configurations CSV (numbers back to floats) for ``summary_rows``. A CSV of a run
    before the certificate has no certificate columns: its verdicts read "" (not judged) and its
    judged statuses are the statuses."""
    numeric = ("load_number", "tip_python_c_m", "python_to_fine_m", "c_to_fine_m", "python_time_s", "c_time_s",
               "python_certificate_margin", "c_certificate_margin")
    rows = read_csv(path)
    for row in rows:
        for side in ("python", "c"):
            row.setdefault(f"{side}_certificate", "")
            row.setdefault(f"{side}_judged_status", row[f"{side}_status"])
        for key in numeric:
            value = row.get(key)
            row[key] = float(value) if value not in ("", None) else float("nan")
    return rows


def walk_rows(args) -> list:
    steps = args.walk_steps or (100 if args.quick else 1000)
    every = args.walk_check_every or (10 if args.quick else 5)
    rows = []
    for robot_label, robot in study_robots().items():
        model, _ = model_pair(robot_label, "pcs", args.cosserat_steps)
        rows.append(check_walk(model, robot, steps, every, args.seed))
    return rows


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    count = args.count if args.count is not None else (10 if args.quick else 5000)
    cosserat = args.cosserat_count if args.cosserat_count is not None else (3 if args.quick else count)
    if args.quick and args.cosserat_steps == 40:
        args.cosserat_steps = 10
    wanted = [m.strip() for m in args.models.split(",") if m.strip()]
    if not wanted or any(m != "cosserat" and not m.startswith("pcs") for m in wanted):
        raise SystemExit(f"--models must be comma-separated cosserat or PCS models (pcs, pcs-1x10, pcs-twin, ...), "
                         f"got {args.models!r}")
    for label in wanted:
        if label != "cosserat":
            pcs_label(label)
    counts = {m: cosserat if m == "cosserat" else count for m in wanted}
    if args.summarize is not None:
        rows = rows_from_csv(args.summarize)
    else:
        rows = [] if args.walks_only else solve_all(args, counts)
    table = summary_rows(rows)
    if rows:
        write_table(rows, args.output / "configurations")
        partial = args.output / "configurations.partial.csv"
        if args.summarize is None and partial.exists():
            partial.unlink()  # configurations.csv now holds every row the partial file kept
        write_table(table, args.output / "cold_starts",
                    title="Cold starts: converged-and-certified, agreement, failures")
    walks = [] if args.no_walks or args.summarize is not None else walk_rows(args)
    if walks:
        write_table(walks, args.output / "walks", title="Random actuator walks under load (PCS order 2)")
    summary = {"quick": bool(args.quick), "environment": environment_note(), "seed": args.seed,
               "counts_per_robot": counts, "cosserat_steps": args.cosserat_steps, "fine_steps": args.fine_steps,
               "table": table, "walks": walks}
    write_summary(args.output, summary, default=float)
    for row in table:  # the headline: converged-and-certified cold starts per robot and model
        print(f"{row['robot']} {row['model']}: {row['configurations']} configurations, converged and stable "
              f"{row['python_ok_percent']:.1f} % (Python), {row['c_ok_percent']:.1f} % (C), certified "
              f"{row['python_certified_percent']:.1f} % / {row['c_certified_percent']:.1f} %, refuted "
              f"{row['python_refuted']} / {row['c_refuted']}, judged statuses agree "
              f"{row['judged_status_agreement_percent']:.1f} %, max tip Python-C {row['max_tip_python_c_m']:.2g} m")
    for walk in walks:
        print(f"walk {walk['robot']} {walk['model']}: {walk['converged_steps']}/{walk['steps']} steps converged, "
              f"{walk['snap_steps']} snaps, {walk['silent_branch_switches']} silent branch switches")
    return summary


if __name__ == "__main__":
    main()
