"""The subcommands of ``ctr-casadi``: ``demo``, ``solve`` and ``path``. Each takes the parsed
arguments and returns the exit code (0 done, 1 a solve did not converge; bad input raises
ValueError, which ``main`` turns into one line and exit code 2)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings

from tqdm import tqdm

from ..apps.figures import plot_backbone_views, plot_path_overview, save_figure
from ..apps.actuation_files import read_actuations_csv
from ..apps.paths import PathSettings, PathStep, follow_path, step_actuations
from ..apps.rerun_logging import RerunLogger
from ..apps.rerun_sinks import wait_for_viewer
from ..description import presets
from ..description.robot import Actuation, ImplausibleValueWarning
from ..models.pcc import PCCModel
from ..models.pcs import PCSModel
from .arguments import (PLOT_SUFFIXES, add_load_arguments, add_model_arguments, add_rerun_arguments,
                        add_robot_argument, check_output_path, finite_float, loads_from, loads_given, make_model,
                        robot_from_argument, robot_label, sink_from_args)

#: Paths with more steps than this get a progress bar on stderr.
PROGRESS_MIN_STEPS = 20


def register_demo(sub) -> None:
    demo = sub.add_parser("demo", help="one robot at a default actuation (table2: the README's, under the Table 3 forces)",
                          description=f"Solve one robot at its demo actuation ({DEMO_RULE}).")
    add_robot_argument(demo)
    add_model_arguments(demo)
    add_load_arguments(demo)
    demo.add_argument("--plot", default="demo_backbone.png", help="backbone PNG (default demo_backbone.png)")
    demo.add_argument("--json", action="store_true", help="print one JSON object")
    demo.add_argument("--compare", action=argparse.BooleanOptionalAction, default=True,
                      help="also solve PCS and PCC and draw them against the --model solution (default on)")
    demo.set_defaults(run=run_demo)


def register_solve(sub) -> None:
    solve = sub.add_parser("solve", help="solve one configuration")
    add_robot_argument(solve)
    solve.add_argument("--alpha", nargs="+", type=finite_float, required=True, help="base rotations [rad]")
    solve.add_argument("--beta", nargs="+", type=finite_float, required=True, help="base positions [m]")
    add_load_arguments(solve)
    add_model_arguments(solve)
    solve.add_argument("--json", action="store_true", help="print one JSON object")
    solve.add_argument("--plot", help="write a backbone PNG")
    solve.set_defaults(run=run_solve)


def register_path(sub) -> None:
    path = sub.add_parser("path", help="follow an actuator path (warm starts, snap detection)",
                          description="Solve a sequence of actuations with warm starts and flag snaps.")
    given = path.add_mutually_exclusive_group(required=True)
    given.add_argument("--preset", help="table6-1 .. table6-4 (the paper's Table 6 paths, Table 5 robot)")
    given.add_argument("--actuations", metavar="FILE.csv",
                       help="one step per row under the header alpha_1..alpha_n,beta_1..beta_n [rad, m] "
                            "(not the --csv result format)")
    path.add_argument("--robot", help="with --actuations: a preset or a .toml robot file (default table2)")
    path.add_argument("--stride", type=int, default=1, help="keep every stride-th step (the first and last kept)")
    add_model_arguments(path)
    add_load_arguments(path)
    path.add_argument("--cold", action="store_true", help="do not warm-start (every step from the cold guess)")
    path.add_argument("--csv", help="write the result, one row per step (step, path_s, alpha_0.., tip, solver)")
    path.add_argument("--plot", help="write an overview figure (shapes, tip trajectory, solver statistics) to this PNG")
    path.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_rerun_arguments(path)
    path.set_defaults(run=run_path)


def report(sol, args, title: str, robot=None, compare=()) -> int:
    """Print a solution (text or ``--json``), draw ``--plot``; exit code 0 iff converged."""
    if args.json:
        print(json.dumps(sol.to_dict(), allow_nan=False))
    else:
        x, y, z = sol.tip_position * 1e3
        print(f"{title}")
        print(f"  model          {sol.model}")
        print(f"  tip position   ({x:.4f}, {y:.4f}, {z:.4f}) mm")
        # Solution.iterations: the solve's rootfinder calls (fast_newton does not count its own
        # Newton iterations), a warm step's chord steps, the Lyapunov loop's iterations
        iterations = f"{sol.iterations} {'iterations' if sol.strategy == 'lyapunov' else 'rootfinder calls'}"
        print(f"  converged      {sol.converged} (residual {sol.residual_norm:.2e}, {iterations}, "
              f"strategy {sol.strategy})")
        print(f"  status         {sol.status.name}: {sol.reason}")
        if sol.stable is not None:
            print(f"  stable         {sol.stable} (stability margin {sol.stability_margin:.3g})")
        print(f"  solve time     {sol.solve_time_s * 1e3:.1f} ms")
        for other in compare:
            print(f"  {other.model:<14} tip error J_e = {100 * other.tip_error(sol):.3f} % of l_1 "
                  f"(converged {other.converged})")
    if args.plot:
        if compare:
            plot_backbone_views(list(compare), args.plot, robot=robot, reference=sol, title=title)
        else:
            plot_backbone_views([sol], args.plot, robot=robot, title=title)
        if not args.json:
            print(f"  backbone plot  {args.plot}")
    return 0 if sol.converged else 1


def numbers(values) -> str:
    """A vector as short text, "(0, 1.5708, 3.1416)" (no float noise)."""
    return "(" + ", ".join(f"{value:.6g}" for value in values) + ")"


def checked_actuation(robot, alpha, beta) -> Actuation:
    """The ``--alpha``/``--beta`` actuation, checked against the robot before any model exists."""
    n = robot.n_tubes
    for option, values in (("--alpha", alpha), ("--beta", beta)):
        if len(values) != n:
            raise ValueError(f"{option[2:]} must have length {n} (one per tube of the robot), got {len(values)} "
                             f"({option} {' '.join(f'{v:g}' for v in values)})")
    with warnings.catch_warnings(record=True) as caught:  # a unit warning only if the actuation is valid:
        warnings.simplefilter("always", ImplausibleValueWarning)  # an error says it too ("beta is in m")
        actuation = Actuation(alpha, beta)
        actuation.validate_for(robot)
    for warning in caught:
        warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    return actuation


def run_solve(args) -> int:
    check_output_path("--plot", args.plot, PLOT_SUFFIXES)
    robot = robot_from_argument(args.robot)
    actuation = checked_actuation(robot, args.alpha, args.beta)
    loads = loads_from(args)
    loads.validate_for(robot, actuation)  # every input checked before a model (or its library) is built
    model = make_model(args, robot)
    sol = model.solve(actuation, loads)
    return report(sol, args, f"{robot_label(robot, args.robot)} robot, alpha={numbers(actuation.alpha)} rad, "
                             f"beta={numbers(actuation.beta)} m", robot=robot)


#: How ``demo`` actuates a robot other than table2 (``demo_actuation``).
DEMO_RULE = ("table2: the README's actuation under the Table 3 tip forces; any other robot: alpha = 0, "
             "beta_n = half the outermost tube's straight length, beta_i = beta_(i+1) + (L_i - L_(i+1)) / 2, "
             "no load unless given")


def demo_actuation(robot) -> Actuation:
    """The demo actuation of a robot other than table2 (``DEMO_RULE``): no rotation; the outermost
    tube's base half its straight length behind the plate; each inner tube's base behind the next
    one's by half their length difference. Then beta_i - beta_(i+1) = l_i - l_(i+1) =
    (L_i - L_(i+1)) / 2 and l_n = Lc_n + Ls_n / 2 > 0: valid whenever the tube lengths do not
    increase outward, which any valid actuation needs (beta_i - beta_(i+1) in [0, L_i - L_(i+1)]);
    otherwise ``validate_for`` names the rule broken."""
    tubes = robot.tubes
    beta = [tubes[-1].straight_length / 2]
    for inner, outer in zip(reversed(tubes[:-1]), reversed(tubes[1:])):
        beta.insert(0, beta[0] + (inner.length - outer.length) / 2)
    actuation = Actuation((0.0,) * robot.n_tubes, tuple(beta))
    actuation.validate_for(robot)
    return actuation


def run_demo(args) -> int:
    check_output_path("--plot", args.plot, PLOT_SUFFIXES)
    robot = robot_from_argument(args.robot)
    table2 = args.robot == "table2"
    actuation = presets.demo_actuation() if table2 else demo_actuation(robot)
    loads = loads_from(args)
    if table2 and not loads_given(args):
        loads, what = presets.table3_loads(), "the Table 3 point forces"
    else:
        what = "the loads given" if loads_given(args) else "no load"
    loads.validate_for(robot, actuation)
    model = make_model(args, robot)
    sol = model.solve(actuation, loads)
    compare = []
    if args.compare:
        compare = [PCSModel(robot, pieces_per_section=args.pieces, order=args.order).solve(actuation, loads),
                   PCCModel(robot).solve(actuation, loads)]
    title = (f"{robot_label(robot, args.robot)} robot under {what}, alpha={numbers(actuation.alpha)} rad, "
             f"beta={numbers(actuation.beta)} m")
    return report(sol, args, title, robot=robot, compare=compare)


def preset_path(name: str, stride: int):
    """(robot, actuations) of ``--preset table6-K``."""
    k = name[len("table6-"):] if name.startswith("table6-") else ""
    if k not in ("1", "2", "3", "4"):
        raise ValueError(f"--preset must be table6-1 .. table6-4, got {name!r}")
    return presets.table5(), presets.table6_path(int(k), stride=stride)


def path_steps(args):
    """(robot, actuations, label) of ``path``: a Table 6 preset or an ``--actuations`` file."""
    if args.stride < 1:
        raise ValueError(f"--stride must be an integer >= 1, got {args.stride}")
    if args.preset is not None:
        if args.robot not in (None, "table5"):
            raise ValueError(f"--robot does not apply to --preset (the Table 6 paths are for table5), got {args.robot!r}")
        robot, actuations = preset_path(args.preset, args.stride)
        return robot, actuations, args.preset
    robot = robot_from_argument(args.robot or "table2")
    Q = read_actuations_csv(args.actuations, robot)
    keep = list(range(0, len(Q), args.stride))
    if keep[-1] != len(Q) - 1:
        keep.append(len(Q) - 1)
    return robot, Q[keep], os.path.basename(args.actuations)


def run_path(args) -> int:
    """Run the ``path`` subcommand; returns the exit code (0 only if every step converged)."""
    robot, steps, label = path_steps(args)
    actuations = step_actuations(steps, robot)
    loads = loads_from(args)
    for k, actuation in enumerate(actuations):
        try:
            loads.validate_for(robot, actuation)
        except ValueError as error:
            raise ValueError(f"{label}: step {k}: {error}") from None
    sink = sink_from_args(args)
    check_output_path("--plot", args.plot, PLOT_SUFFIXES)
    check_output_path("--csv", args.csv, (".csv",))
    check_output_path("--rerun", getattr(args, "rerun", None), (".rrd",))
    # A file gets the whole path as one block of columns; a live viewer sees it grow in blocks.
    # (Attached before the model is built: a viewer that cannot start fails in seconds.)
    block = len(actuations) if sink is not None and sink.kind == "save" else 25
    logger = RerunLogger(robot, sink, block_size=block) if sink is not None else None
    model = make_model(args, robot)
    show_progress = not args.no_progress and len(actuations) > PROGRESS_MIN_STEPS
    bar = tqdm(total=len(actuations), desc=label, unit="step", file=sys.stderr, disable=not show_progress)

    def on_step(step: PathStep, total: int) -> None:
        if logger is not None:
            logger.log_step(step)
        bar.update(1)
        if step.snap:
            bar.set_postfix_str(f"snap at step {step.index}")

    result = follow_path(model, actuations, loads, settings=PathSettings(warm_start=not args.cold), on_step=on_step,
                         progress=False)  # the command draws its own bar (with snap notes)
    bar.close()
    if logger is not None:
        if sink.kind == "serve":
            wait_for_viewer(logger.server_uri)
        logger.close()
    written = [args.rerun] if getattr(args, "rerun", None) else []
    if args.csv:
        result.write_csv(args.csv)
        written.append(args.csv)
    if args.plot:
        save_figure(plot_path_overview(result, robot), args.plot)
        written.append(args.plot)
    failed = [step.index for step in result.steps if not step.solution.converged]
    print(
        f"{label}: {len(result)} steps, model {result.model}, "
        f"{len(result) - len(failed)} converged, {int(result.iterations[result.iterations >= 0].sum())} Newton "
        f"iterations{' (of the steps that count them)' if (result.iterations < 0).any() else ''}, "
        f"snaps at steps {result.snaps if result.snaps else 'none'}"
    )
    for path in written:
        print(f"  wrote {path}")
    if failed:
        first = result.steps[failed[0]].solution
        print(f"ctr-casadi: error: {len(failed)} steps did not converge (first: {failed[0]}, "
              f"{first.status.name}: {first.reason})", file=sys.stderr)
        return 1
    return 0
