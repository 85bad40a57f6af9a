"""``ctr-casadi design PROBLEM.toml``: a design optimization from a problem file
(``ctr_casadi.design.problem_file``, docs/design.md), solved by ``cc.design.optimize``.

    ctr-casadi design PROBLEM.toml [-o DIR]

Writes into DIR (default ``<problem>_design/``): ``robot.toml`` (the optimized robot, a robot file),
``actuations.csv`` (one row per target, the ``--actuations`` format of ``ctr-casadi path``) and
``verification.csv`` (cold PCS and Cosserat errors per target); prints the design and the
verification. Exit status 0 when every target is verified, 1 when not, 2 on a bad problem file.
"""

from __future__ import annotations

import csv
from pathlib import Path

from ..apps.actuation_files import write_actuations_csv
from ..design.optimization import optimize
from ..design.problem_file import read_problem


def register(sub) -> None:
    """Add the ``design`` subcommand to the subparsers ``sub``."""
    parser = sub.add_parser("design", help="optimize tube parameters so the robot reaches targets (IPOPT)",
                            description="Design optimization from a TOML problem file (docs/design.md).")
    parser.add_argument("problem", metavar="PROBLEM.toml", help="the problem file")
    parser.add_argument("-o", "--output", metavar="DIR", help="folder of the results (default <problem>_design)")
    parser.set_defaults(run=run_design)


def _output(args) -> Path:
    output = Path(args.output) if args.output else Path(args.problem).with_suffix("").with_name(
        Path(args.problem).stem + "_design")
    if output.exists() and not output.is_dir():
        raise ValueError(f"--output must be a folder, got the file {str(output)!r}")
    return output


def run_design(args) -> int:
    problem = read_problem(args.problem)  # every input checked before a model is built
    output = _output(args)
    result = optimize(**problem.arguments())
    output.mkdir(parents=True, exist_ok=True)
    result.robot.to_file(output / "robot.toml")
    write_actuations_csv(output / "actuations.csv", result.actuations)
    table = result.table()
    with open(output / "verification.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    print(f"IPOPT: {result.return_status} (stopping rule: {result.stop_reason}), {result.iterations} iterations")
    for name, unit, start, value in zip(result.parameters, result.units, result.design_start, result.design):
        print(f"  {name:<20} {start:10.4g} -> {value:10.4g} {unit}")
    for row in table:
        cosserat = f", Cosserat {row['cosserat_tip_error_mm']:.3g} mm" if "cosserat_tip_error_mm" in row else ""
        print(f"  target {row['target']}: cold PCS {row['pcs_tip_error_mm']:.3g} mm{cosserat}, "
              f"margin {row['stability_margin']:.3g}")
    verdict = "every target verified" if result.verified else "NOT every target verified"
    print(f"{verdict}; wrote {output / 'robot.toml'}, {output / 'actuations.csv'}, {output / 'verification.csv'}")
    return 0 if result.verified else 1
