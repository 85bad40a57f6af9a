"""Cold starts at scale: random valid configurations of the Table 2 and Table 5 robots under
random loads, solved cold in Python and in generated C (PCS order 2 and Cosserat), every failure
classified by status, every converged solve checked against the slow fine-step load path; and
random actuator walks under load checked against cold solves.

    python -m studies.cold_starts.run [--quick] [--count N] [--cosserat-count N] [--workers N]

Per robot: ``--count`` configurations for PCS (default 5000, quick 10) and ``--cosserat-count`` for
Cosserat (default: ``--count``; quick 3), the load cases of ``configurations.LOAD_CASES`` in turn.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np

import ctr_casadi as cc
from studies.common import Progress, environment_note, parse_arguments, write_summary, write_table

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
    parser.add_argument("--models", default="pcs,cosserat", help="comma-separated subset of pcs,cosserat")
    parser.add_argument("--no-walks", action="store_true", help="skip the random actuator walks")


def model_pair(robot_label: str, model_label: str, cosserat_steps: int):
    """(model, generated library) of this process, built once."""
    key = (robot_label, model_label, cosserat_steps)
    if key not in _MODELS:
        robot = study_robots()[robot_label].robot
        if model_label == "pcs":
            model = cc.PCSModel(robot, pieces_per_section=5, order=2, point_force_slots=0)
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
    units = []
    for robot_label, robot in study_robots().items():
        drawn = list(enumerate(configurations(robot, max(counts.values()), args.seed)))
        for model_label, count in counts.items():
            cases = [(k, *c) for k, c in drawn[:count]]
            units += [(robot_label, model_label, args.cosserat_steps, args.fine_steps, cases[i:i + CHUNK])
                      for i in range(0, len(cases), CHUNK)]
    return units


def solve_all(args, counts: dict) -> list:
    """Every configuration's row, in work units of ``CHUNK`` (on ``args.workers`` processes)."""
    units = _units(args, counts)
    progress = Progress(len(units), "cold starts", not args.no_progress)
    rows = []
    if args.workers <= 1:
        for unit in units:
            rows += run_chunk(*unit)
            progress.step(f"{unit[0]} {unit[1]}")
        return rows
    with ProcessPoolExecutor(args.workers) as pool:
        for unit_rows in pool.map(run_chunk, *zip(*units)):
            rows += unit_rows
            progress.step(f"{unit_rows[0]['robot']} {unit_rows[0]['model']}" if unit_rows else "")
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
    if not wanted or set(wanted) - {"pcs", "cosserat"}:
        raise SystemExit(f"--models must be a comma-separated subset of pcs,cosserat, got {args.models!r}")
    counts = {m: count if m == "pcs" else cosserat for m in wanted}
    rows = solve_all(args, counts)
    write_table(rows, args.output / "configurations")
    table = summary_rows(rows)
    write_table(table, args.output / "cold_starts", title="Cold starts: converged-and-stable, agreement, failures")
    walks = [] if args.no_walks else walk_rows(args)
    if walks:
        write_table(walks, args.output / "walks", title="Random actuator walks under load (PCS order 2)")
    summary = {"quick": bool(args.quick), "environment": environment_note(), "seed": args.seed,
               "counts_per_robot": counts, "cosserat_steps": args.cosserat_steps, "fine_steps": args.fine_steps,
               "table": table, "walks": walks}
    write_summary(args.output, summary, default=float)
    return summary


if __name__ == "__main__":
    main()
