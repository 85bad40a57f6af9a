"""The subcommands of ``ctr-casadi``: ``demo``, ``solve`` and ``path``. Each takes the parsed
arguments and returns the exit code (0 done, 1 a solve did not converge; bad input raises
ValueError, which ``main`` turns into one line and exit code 2)."""

from __future__ import annotations

import json
import sys

from tqdm import tqdm

from ..apps.figures import plot_backbone_views, plot_path_overview, save_figure
from ..apps.paths import PathSettings, PathStep, follow_path
from ..apps.rerun_logging import RerunLogger
from ..apps.rerun_sinks import wait_for_viewer
from ..description import presets
from ..description.robot import Actuation
from ..models.pcc import PCCModel
from ..models.pcs import PCSModel
from .arguments import PLOT_SUFFIXES, ROBOTS, check_output_path, loads_from, make_model, sink_from_args

#: Paths with more steps than this get a progress bar on stderr.
PROGRESS_MIN_STEPS = 20


def report(sol, args, title: str, robot=None, compare=()) -> int:
    """Print a solution (text or ``--json``), draw ``--plot``; exit code 0 iff converged."""
    if args.json:
        print(json.dumps(sol.to_dict(), allow_nan=False))
    else:
        x, y, z = sol.tip_position * 1e3
        print(f"{title}")
        print(f"  model          {sol.model}")
        print(f"  tip position   ({x:.4f}, {y:.4f}, {z:.4f}) mm")
        print(f"  converged      {sol.converged} (residual {sol.residual_norm:.2e}, "
              f"{sol.iterations} Newton iterations, strategy {sol.strategy})")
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


def run_solve(args) -> int:
    if args.robot not in ROBOTS:
        raise ValueError(f"--robot must be one of {sorted(ROBOTS)}, got {args.robot!r}")
    check_output_path("--plot", args.plot, PLOT_SUFFIXES)
    robot = ROBOTS[args.robot]()
    actuation = Actuation(args.alpha, args.beta)
    loads = loads_from(args)
    model = make_model(args, robot)
    sol = model.solve(actuation, loads)
    return report(sol, args, f"{args.robot} robot, alpha={list(actuation.alpha)}, beta={list(actuation.beta)}",
                  robot=robot)


def run_demo(args) -> int:
    check_output_path("--plot", args.plot, PLOT_SUFFIXES)
    robot = presets.table2()
    model = make_model(args, robot)
    actuation, loads = presets.demo_actuation(), presets.table3_loads()
    sol = model.solve(actuation, loads)
    compare = []
    if args.compare:
        compare = [PCSModel(robot, pieces_per_section=args.pieces, order=args.order).solve(actuation, loads),
                   PCCModel(robot).solve(actuation, loads)]
    title = "Table 2 robot under the Table 3 point forces, alpha=(0, pi/2, pi), beta=(0.12, 0.07, 0.06) m"
    return report(sol, args, title, robot=robot, compare=compare)


def preset_path(name: str, stride: int):
    """(robot, actuations) of ``--preset table6-K``."""
    if not name.startswith("table6-"):
        raise ValueError(f"--preset must be table6-1 .. table6-4, got {name!r}")
    try:
        k = int(name.split("-", 1)[1])
    except ValueError:
        raise ValueError(f"--preset must be table6-1 .. table6-4, got {name!r}") from None
    return presets.table5(), presets.table6_path(k, stride=stride)


def run_path(args) -> int:
    """Run the ``path`` subcommand; returns the exit code (0 only if every step converged)."""
    robot, actuations = preset_path(args.preset, args.stride)
    loads = loads_from(args)
    for actuation in actuations:
        loads.validate_for(robot, actuation)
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
    bar = tqdm(total=len(actuations), desc=args.preset, unit="step", file=sys.stderr, disable=not show_progress)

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
        f"{args.preset}: {len(result)} steps, model {result.model}, "
        f"{len(result) - len(failed)} converged, {int(result.iterations.sum())} Newton iterations, "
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
