"""The ``ctr-casadi`` command line.

    ctr-casadi demo [--plot demo_backbone.png] [--json]
    ctr-casadi solve --robot table2 --alpha A1 A2 A3 --beta B1 B2 B3 [--tip-force TUBE FX FY FZ]...
                     [--tip-moment MX MY MZ] [--point-force S FX FY FZ]... [--distributed-force FX FY FZ]
                     [--gravity [GX GY GZ]] [--model cosserat|pcs|pcc] [--json] [--plot out.png]

Bad input exits with status 2 and one line on stderr naming the field and the rule; a solve that
does not converge exits with status 1 (the result is still printed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

from . import presets
from .loads import DEFAULT_GRAVITY, Loads
from .robot import Actuation

ROBOTS = {"table2": presets.table2, "table5": presets.table5}
MODELS = ("cosserat", "pcs", "pcc")


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line (no usage dump)."""

    def error(self, message):
        raise ValueError(message)


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def check_output_path(option: str, path, suffixes: tuple[str, ...]) -> None:
    """Fail before any work if an output file cannot be written (suffix, existing folder)."""
    if path is None:
        return
    text = str(path)
    if not text.lower().endswith(suffixes):
        raise ValueError(f"{option} must end in {' or '.join(suffixes)}, got {text!r}")
    folder = os.path.dirname(os.path.abspath(text))
    if not os.path.isdir(folder):
        raise ValueError(f"{option}: folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"{option}: folder {folder!r} is not writable")


PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Model choice and discretization (shared by the subcommands that solve)."""
    parser.add_argument("--model", choices=MODELS, default="cosserat", help="shape model (default cosserat)")
    parser.add_argument("--steps", type=int, default=40, help="Cosserat RK4 steps per segment (default 40)")
    parser.add_argument("--pieces", type=int, default=5, help="PCS pieces per section (default 5)")
    parser.add_argument("--order", type=int, default=2, choices=(1, 2), help="PCS order (1 = the paper's)")


def make_model(args, robot):
    """The model named by ``--model`` for ``robot``."""
    if args.model == "cosserat":
        from .cosserat import CosseratModel

        return CosseratModel(robot, steps_per_segment=args.steps)
    if args.model == "pcs":
        from .pcs import PCSModel

        return PCSModel(robot, pieces_per_section=args.pieces, order=args.order)
    from .pcc import PCCModel

    return PCCModel(robot)


def _add_load_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tip-force", nargs=4, action="append", default=[], metavar=("TUBE", "FX", "FY", "FZ"),
                        help="point force [N] at the tip of tube TUBE (0 = innermost); repeatable")
    parser.add_argument("--tip-moment", nargs=3, type=_finite_float, metavar=("MX", "MY", "MZ"),
                        help="point moment [N m] at the robot tip")
    parser.add_argument("--point-force", nargs=4, type=_finite_float, action="append", default=[],
                        metavar=("S", "FX", "FY", "FZ"), help="point force [N] at arc length S [m]; repeatable")
    parser.add_argument("--distributed-force", nargs=3, type=_finite_float, metavar=("FX", "FY", "FZ"),
                        help="uniform force per length [N/m] over the exposed robot")
    parser.add_argument("--gravity", nargs="*", type=_finite_float, metavar="G",
                        help=f"self-weight; no value = {DEFAULT_GRAVITY} m/s^2, or GX GY GZ")


def _loads_from(args) -> Loads:
    tip_forces = {}
    for tube, *force in args.tip_force:
        try:
            index = int(tube)
        except ValueError:
            raise ValueError(f"--tip-force TUBE must be a tube index (int), got {tube!r}") from None
        if index in tip_forces:
            raise ValueError(f"--tip-force names tube {index} twice")
        try:
            tip_forces[index] = tuple(_finite_float(f) for f in force)
        except argparse.ArgumentTypeError as error:
            raise ValueError(f"--tip-force {tube}: {error}") from None
    gravity = None
    if args.gravity is not None:
        if len(args.gravity) not in (0, 3):
            raise ValueError(f"--gravity takes no value or 3 values (GX GY GZ), got {len(args.gravity)}")
        gravity = tuple(args.gravity) if args.gravity else DEFAULT_GRAVITY
    return Loads(
        tip_forces=tip_forces,
        tip_moment=args.tip_moment,
        point_forces=[(s, (fx, fy, fz)) for s, fx, fy, fz in args.point_force],
        distributed_force=args.distributed_force,
        gravity=gravity,
    )


def _report(sol, args, title: str, robot=None, compare=()) -> int:
    if args.json:
        print(json.dumps(sol.to_dict(), allow_nan=False))
    else:
        x, y, z = sol.tip_position * 1e3
        print(f"{title}")
        print(f"  model          {sol.model}")
        print(f"  tip position   ({x:.4f}, {y:.4f}, {z:.4f}) mm")
        print(f"  converged      {sol.converged} (residual {sol.residual_norm:.2e}, "
              f"{sol.iterations} Newton iterations, strategy {sol.strategy})")
        print(f"  solve time     {sol.solve_time_s * 1e3:.1f} ms")
        for other in compare:
            print(f"  {other.model:<14} tip error J_e = {100 * other.tip_error(sol):.3f} % of l_1 "
                  f"(converged {other.converged})")
    if args.plot:
        from .figures import plot_backbone_views

        plot_backbone_views(list(compare), args.plot, robot=robot, reference=sol, title=title) if compare \
            else plot_backbone_views([sol], args.plot, robot=robot, title=title)
        if not args.json:
            print(f"  backbone plot  {args.plot}")
    return 0 if sol.converged else 1


def _run_solve(args) -> int:
    if args.robot not in ROBOTS:
        raise ValueError(f"--robot must be one of {sorted(ROBOTS)}, got {args.robot!r}")
    check_output_path("--plot", args.plot, PLOT_SUFFIXES)
    robot = ROBOTS[args.robot]()
    actuation = Actuation(args.alpha, args.beta)
    loads = _loads_from(args)
    model = make_model(args, robot)
    sol = model.solve(actuation, loads)
    return _report(sol, args, f"{args.robot} robot, alpha={list(actuation.alpha)}, beta={list(actuation.beta)}",
                   robot=robot)


def _run_demo(args) -> int:
    check_output_path("--plot", args.plot, PLOT_SUFFIXES)
    robot = presets.table2()
    model = make_model(args, robot)
    actuation, loads = presets.demo_actuation(), presets.table3_loads()
    sol = model.solve(actuation, loads)
    compare = []
    if args.compare:
        from .pcc import PCCModel
        from .pcs import PCSModel

        compare = [PCSModel(robot, pieces_per_section=args.pieces, order=args.order).solve(actuation, loads),
                   PCCModel(robot).solve(actuation, loads)]
    title = "Table 2 robot under the Table 3 point forces, alpha=(0, pi/2, pi), beta=(0.12, 0.07, 0.06) m"
    return _report(sol, args, title, robot=robot, compare=compare)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ctr-casadi", description="Shapes of externally loaded concentric tube robots.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    demo = sub.add_parser("demo", help="the Table 2 robot under the Table 3 point forces")
    add_model_arguments(demo)
    demo.add_argument("--plot", default="demo_backbone.png", help="backbone PNG (default demo_backbone.png)")
    demo.add_argument("--json", action="store_true", help="print one JSON object")
    demo.add_argument("--compare", action=argparse.BooleanOptionalAction, default=True,
                      help="also solve PCS and PCC and draw them against the --model solution (default on)")
    demo.set_defaults(run=_run_demo)

    solve = sub.add_parser("solve", help="solve one configuration")
    solve.add_argument("--robot", default="table2", help=f"preset robot: {', '.join(ROBOTS)}")
    solve.add_argument("--alpha", nargs="+", type=_finite_float, required=True, help="base rotations [rad]")
    solve.add_argument("--beta", nargs="+", type=_finite_float, required=True, help="base positions [m]")
    _add_load_arguments(solve)
    add_model_arguments(solve)
    solve.add_argument("--json", action="store_true", help="print one JSON object")
    solve.add_argument("--plot", help="write a backbone PNG")
    solve.set_defaults(run=_run_solve)
    from .paths import add_path_parser  # the `path` subcommand (issue 5)

    add_path_parser(sub)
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
