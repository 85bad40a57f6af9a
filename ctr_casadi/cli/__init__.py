"""The ``ctr-casadi`` command line.

    ctr-casadi demo [--plot demo_backbone.png] [--json]
    ctr-casadi solve --robot table2 --alpha A1 A2 A3 --beta B1 B2 B3 [--tip-force TUBE FX FY FZ]...
                     [--tip-moment MX MY MZ] [--point-force S FX FY FZ]... [--distributed-force FX FY FZ]
                     [--gravity [GX GY GZ]] [--model cosserat|pcs|pcc] [--json] [--plot out.png]
    ctr-casadi path --preset table6-1 [--rerun out.rrd] [--plot out.png] [--csv out.csv]

Bad input exits with status 2 and one line on stderr naming the field and the rule; a solve that
does not converge exits with status 1 (the result is still printed). All argument parsing of the
project lives in this package (``arguments``); the subcommands are in ``commands``.
"""

from __future__ import annotations

import argparse
import sys

from .arguments import (ROBOTS, Parser, add_load_arguments, add_model_arguments, add_rerun_arguments,
                        finite_float)
from ..apps.rerun_sinks import ViewerUnavailable
from .commands import run_demo, run_path, run_solve


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="ctr-casadi", description="Shapes of externally loaded concentric tube robots.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    demo = sub.add_parser("demo", help="the Table 2 robot under the Table 3 point forces")
    add_model_arguments(demo)
    demo.add_argument("--plot", default="demo_backbone.png", help="backbone PNG (default demo_backbone.png)")
    demo.add_argument("--json", action="store_true", help="print one JSON object")
    demo.add_argument("--compare", action=argparse.BooleanOptionalAction, default=True,
                      help="also solve PCS and PCC and draw them against the --model solution (default on)")
    demo.set_defaults(run=run_demo)

    solve = sub.add_parser("solve", help="solve one configuration")
    solve.add_argument("--robot", default="table2", help=f"preset robot: {', '.join(ROBOTS)}")
    solve.add_argument("--alpha", nargs="+", type=finite_float, required=True, help="base rotations [rad]")
    solve.add_argument("--beta", nargs="+", type=finite_float, required=True, help="base positions [m]")
    add_load_arguments(solve)
    add_model_arguments(solve)
    solve.add_argument("--json", action="store_true", help="print one JSON object")
    solve.add_argument("--plot", help="write a backbone PNG")
    solve.set_defaults(run=run_solve)

    path = sub.add_parser("path", help="follow an actuator path (warm starts, snap detection)",
                          description="Solve a sequence of actuations with warm starts and flag snaps.")
    path.add_argument("--preset", required=True, help="table6-1 .. table6-4 (the paper's Table 6 paths)")
    path.add_argument("--stride", type=int, default=1, help="keep every stride-th sample of the path")
    add_model_arguments(path)
    add_load_arguments(path)
    path.add_argument("--cold", action="store_true", help="do not warm-start (every step from the cold guess)")
    path.add_argument("--csv", help="write one row per step to this CSV file")
    path.add_argument("--plot", help="write an overview figure (shapes, tip trajectory, solver statistics) to this PNG")
    path.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_rerun_arguments(path)
    path.set_defaults(run=run_path)
    return parser


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.run(args)
    except (ValueError, argparse.ArgumentTypeError) as error:
        print(f"ctr-casadi: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # e.g. the disk filled up while writing an output
        print(f"ctr-casadi: error: {error}", file=sys.stderr)
        return 2
    except ViewerUnavailable as error:  # a Rerun viewer that cannot start or stopped answering
        print(f"ctr-casadi: error: {error}", file=sys.stderr)
        return 2


__all__ = ["build_parser", "main"]
