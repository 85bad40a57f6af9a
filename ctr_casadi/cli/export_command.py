"""``ctr-casadi export``: the generated C of a robot's model as a folder that builds on its own
with CMake (``ctr_casadi.codegen.export``: the C sources, the controller header with the robot's
design vector, ``CMakeLists.txt``, ``example.c``, ``README.md``).

    ctr-casadi export [--robot table2|table5|FILE.toml] [--model cosserat|pcs|pcc] [--steps N]
                      [--pieces N] [--order 1|2|4] [--point-force-slots K] [--name ctr_robot]
                      [-o DIR] [--compile]

Every option is checked before the model is built; ``--compile`` also builds ``lib<name>.so``
(through the build cache, announced on stderr). Prints the folder, its files and the build
commands.
"""

from __future__ import annotations

from pathlib import Path

from ..codegen.export import export
from ..codegen.plan import check_name
from ..models.cosserat import CosseratModel
from ..models.pcc import PCCModel
from ..models.pcs import PCSModel
from .arguments import add_model_arguments, add_robot_argument, robot_from_argument, robot_label

#: Point-force slots of an exported model unless ``--point-force-slots`` says otherwise (the models' default).
DEFAULT_SLOTS = 2


def register(sub) -> None:
    """Add the ``export`` subcommand to the subparsers ``sub``."""
    parser = sub.add_parser("export", help="write the generated C of a model as a CMake project",
                            description="Write the generated C of a robot's model, its controller header, a "
                                        "CMakeLists.txt (static library + example) and a README into a folder.")
    add_robot_argument(parser)
    add_model_arguments(parser)
    parser.add_argument("--point-force-slots", type=int, default=DEFAULT_SLOTS, metavar="K",
                        help=f"point forces the generated code takes (s, fx, fy, fz each; default {DEFAULT_SLOTS})")
    parser.add_argument("--name", default="ctr_robot",
                        help="library name, a C identifier that prefixes every symbol (default ctr_robot)")
    parser.add_argument("-o", "--output", metavar="DIR", help="folder to write (created; default ./<name>)")
    parser.add_argument("--compile", action="store_true", help="also compile lib<name>.so (10-70 s, cached)")
    parser.set_defaults(run=run_export)


def _output(args) -> Path:
    output = Path(args.output if args.output is not None else args.name)
    if output.exists() and not output.is_dir():
        raise ValueError(f"--output must be a folder, got the file {str(output)!r}")
    return output


#: Model arguments as the CLI spells them, for the models' ValueErrors.
_OPTIONS = {"steps_per_segment": "--steps", "pieces_per_section": "--pieces", "point_force_slots": "--point-force-slots"}


def _model(args, robot):
    try:
        return _build_model(args, robot)
    except ValueError as error:
        message = str(error)
        for field, option in _OPTIONS.items():
            message = message.replace(field, option)
        raise ValueError(message) from None


def _build_model(args, robot):
    if args.point_force_slots < 0:
        raise ValueError(f"--point-force-slots must be an integer >= 0, got {args.point_force_slots}")
    slots = args.point_force_slots
    if args.model == "cosserat":
        return CosseratModel(robot, steps_per_segment=args.steps, point_force_slots=slots)
    if args.model == "pcs":
        return PCSModel(robot, pieces_per_section=args.pieces, order=args.order, point_force_slots=slots)
    return PCCModel(robot, point_force_slots=slots)


def run_export(args) -> int:
    try:
        check_name(args.name)
    except ValueError as error:
        raise ValueError(f"--{error}") from None
    output = _output(args)
    robot = robot_from_argument(args.robot)
    model = _model(args, robot)
    done = export(model, output, args.name, compile=args.compile)
    print(f"exported the {model.name} model of {robot_label(robot, args.robot)} ({model.n_tubes} tubes) "
          f"as {done.name} to {done.directory}" + (f" (C reused from {done.sources_from})" if done.sources_from else ""))
    for file in done.files:
        print(f"  {file.name}")
    folder = str(done.directory)
    print(f"build: cmake -S {folder} -B {folder}/build -DCMAKE_BUILD_TYPE=Release && cmake --build {folder}/build "
          f"&& {folder}/build/example")
    return 0
