"""The ``ctr-casadi`` command line.

    ctr-casadi demo [--robot table2|FILE.toml] [--plot demo_backbone.png] [--json]
    ctr-casadi solve --robot table2|table5|FILE.toml --alpha A1 A2 A3 --beta B1 B2 B3 [--tip-force TUBE FX FY FZ]...
                     [--tip-moment MX MY MZ] [--point-force S FX FY FZ]... [--distributed-force FX FY FZ]
                     [--gravity [GX GY GZ]] [--model cosserat|pcs|pcc] [--json] [--plot out.png]
    ctr-casadi path (--preset table6-1 | --actuations STEPS.csv [--robot table2|FILE.toml])
                    [--rerun out.rrd] [--plot out.png] [--csv out.csv]

``--actuations`` takes a header ``alpha_1 .. alpha_n, beta_1 .. beta_n`` [rad, m] and one row per
step (``apps.actuation_files``); ``--csv`` writes a result (``step, path_s, alpha_0 ..``, tips,
solver statistics), which is not an ``--actuations`` file. Every input (robot, actuations, loads,
outputs) is checked before a model is built, so a bad one fails at once, never after a C build.
Bad input exits with status 2 and one line on stderr naming the field and the rule; a solve that
does not converge exits with status 1 (the result is still printed). A valid but implausible
value (an angle in degrees, a length in mm) is solved as given, with one line
``ctr-casadi: warning: ...`` naming the unit expected. All argument parsing of the
project lives in this package (``arguments``); the subcommands are in ``commands``.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from . import commands
from . import export_command
from . import design_command
from . import calibrate_command
from ..apps.rerun_sinks import ViewerUnavailable
from .arguments import Parser

#: The subcommands, in the order of ``ctr-casadi --help``: each is a ``register(sub)`` that adds its
#: parser to the subparsers ``sub`` and sets ``run`` (a function of the parsed arguments returning
#: the exit code). A new subcommand module adds one line here.
SUBCOMMANDS = (
    commands.register_demo,
    commands.register_solve,
    commands.register_path,
    export_command.register,
    design_command.register,
    calibrate_command.register,
)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="ctr-casadi", description="Shapes of externally loaded concentric tube robots.")
    sub = parser.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")
    for register in SUBCOMMANDS:
        register(sub)
    parser.set_defaults(run=lambda args: _no_command(sub))
    return parser


def _no_command(sub) -> int:
    raise ValueError(f"a command is required: {', '.join(sub.choices)} (ctr-casadi COMMAND --help for its options)")


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as the one line ``ctr-casadi: warning: ...`` on stderr (no source location)."""
    print(f"ctr-casadi: warning: {' '.join(str(message).split())}", file=sys.stderr)


def main(argv=None) -> int:
    with warnings.catch_warnings():
        warnings.showwarning = _warning_line
        return _main(argv)


def _main(argv) -> int:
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


__all__ = ["SUBCOMMANDS", "build_parser", "main"]
