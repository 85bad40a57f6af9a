"""Argument parsing of the ``ctr-casadi`` command: every option that names a robot, a model, a
load, an output or a Rerun sink, and its conversion to library objects. Errors are ValueErrors
that ``main`` prints as one line."""

from __future__ import annotations

import argparse
import difflib
import re
import math
import os
import sys

from ..apps.rerun_sinks import RerunSink
from ..description.loads import DEFAULT_GRAVITY, Loads
from ..description.robot import Robot
from ..description.robot_file import PRESETS, load_robot
from ..models.cosserat import CosseratModel
from ..models.pcc import PCCModel
from ..models.pcs import PCSModel
from ..models.pcs_pieces import ORDERS

#: The robots ``--robot`` knows by name (anything else is a .toml robot file).
ROBOTS = tuple(PRESETS)
MODELS = ("cosserat", "pcs", "pcc")
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line (no usage dump), takes no abbreviated
    options, and names a misspelled option with a suggestion before it complains about anything
    else (a typo in ``--alpha`` would otherwise surface as "--alpha is required")."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        # argparse takes "-1e-3" for an option (its matcher knows no exponents); forces are numbers
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message):
        raise ValueError(message)

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        if not self._subparsers:  # a parser with subcommands hands the options on to them
            self._check_option_names(args)
        return super().parse_known_args(args, namespace)

    def _check_option_names(self, args) -> None:
        known = [option for option in self._option_string_actions if option.startswith("--")]
        for token in args:
            if token == "--":
                return
            if not token.startswith("-") or _is_number(token):
                continue
            option = token.split("=", 1)[0]
            if option not in self._option_string_actions:
                close = difflib.get_close_matches(option, known, n=1, cutoff=0.6)
                hint = f" (did you mean {close[0]}?)" if close else ""
                raise ValueError(f"unrecognized option {option}{hint}")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def finite_float(text: str) -> float:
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


def add_robot_argument(parser: argparse.ArgumentParser) -> None:
    """``--robot``: a preset name or a TOML robot file (``robot_from_argument``)."""
    parser.add_argument("--robot", default="table2",
                        help=f"a preset ({', '.join(ROBOTS)}; default table2) or a .toml robot file (SI units)")


def robot_from_argument(text: str) -> Robot:
    """The robot of ``--robot``: a preset name or a path ending in .toml (``load_robot``)."""
    if text not in ROBOTS and not text.lower().endswith(".toml"):
        raise ValueError(f"--robot must be a preset ({', '.join(ROBOTS)}) or a .toml robot file, got {text!r}")
    try:
        return load_robot(text)
    except ValueError as error:
        raise ValueError(f"--robot: {error}") from None


def robot_label(robot: Robot, spec: str) -> str:
    """How output names the robot of ``--robot spec``: its own name, else the preset or file name."""
    return robot.name or os.path.basename(spec)


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Model choice and discretization (shared by the subcommands that solve)."""
    parser.add_argument("--model", choices=MODELS, default="cosserat", help="shape model (default cosserat)")
    parser.add_argument("--steps", type=int, default=40, help="Cosserat RK4 steps per segment (default 40)")
    parser.add_argument("--pieces", type=int, default=5, help="PCS pieces per section (default 5)")
    parser.add_argument("--order", type=int, default=2, choices=ORDERS,
                        help="PCS order: 1 = the paper's, 2 = midpoint strain (default), 4 = Gauss-point strains")


def make_model(args, robot):
    """The model named by ``--model`` for ``robot``."""
    if args.model == "cosserat":
        return CosseratModel(robot, steps_per_segment=args.steps)
    if args.model == "pcs":
        return PCSModel(robot, pieces_per_section=args.pieces, order=args.order)
    return PCCModel(robot)


def add_load_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tip-force", nargs=4, action="append", default=[], metavar=("TUBE", "FX", "FY", "FZ"),
                        help="point force [N] at the tip of tube TUBE (0 = innermost); repeatable")
    parser.add_argument("--tip-moment", nargs=3, type=finite_float, metavar=("MX", "MY", "MZ"),
                        help="point moment [N m] at the robot tip")
    parser.add_argument("--point-force", nargs=4, type=finite_float, action="append", default=[],
                        metavar=("S", "FX", "FY", "FZ"), help="point force [N] at arc length S [m]; repeatable")
    parser.add_argument("--distributed-force", nargs=3, type=finite_float, metavar=("FX", "FY", "FZ"),
                        help="uniform force per length [N/m] over the exposed robot")
    parser.add_argument("--gravity", nargs="*", type=finite_float, metavar="G",
                        help=f"self-weight; no value = {DEFAULT_GRAVITY} m/s^2, or GX GY GZ")


def loads_given(args) -> bool:
    """Whether any option of ``add_load_arguments`` was given."""
    return bool(args.tip_force or args.tip_moment is not None or args.point_force
                or args.distributed_force is not None or args.gravity is not None)


def loads_from(args) -> Loads:
    """The ``Loads`` of the arguments of ``add_load_arguments``."""
    tip_forces = {}
    for tube, *force in args.tip_force:
        try:
            index = int(tube)
        except ValueError:
            raise ValueError(f"--tip-force TUBE must be a tube index (int), got {tube!r}") from None
        if index in tip_forces:
            raise ValueError(f"--tip-force names tube {index} twice")
        try:
            tip_forces[index] = tuple(finite_float(f) for f in force)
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


def add_rerun_arguments(parser) -> None:
    """Add ``--rerun OUT.rrd``, ``--rerun-spawn``, ``--rerun-serve`` (and ``--rerun-grpc-port``)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--rerun", metavar="OUT.rrd", help="save a Rerun recording to this file (open: rerun OUT.rrd)")
    group.add_argument("--rerun-spawn", action="store_true", help="stream to a newly spawned Rerun viewer")
    group.add_argument("--rerun-serve", action="store_true", help="serve the recording over gRPC and the web viewer")
    parser.add_argument("--rerun-grpc-port", type=int, default=None, help="gRPC port for --rerun-serve")


def sink_from_args(args) -> RerunSink | None:
    """The sink chosen by the arguments of ``add_rerun_arguments`` (None: no Rerun output)."""
    port = getattr(args, "rerun_grpc_port", None)
    if port is not None and not getattr(args, "rerun_serve", False):
        raise ValueError("--rerun-grpc-port needs --rerun-serve")
    if getattr(args, "rerun", None):
        if not str(args.rerun).endswith(".rrd"):
            raise ValueError(f"--rerun must name an .rrd file, got {args.rerun!r}")
        return RerunSink.save(args.rerun)
    if getattr(args, "rerun_spawn", False):
        return RerunSink.spawn()
    if getattr(args, "rerun_serve", False):
        return RerunSink.serve(grpc_port=port)
    return None


