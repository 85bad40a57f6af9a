"""The controller header ``<name>_controller.h``: sizes, load-vector and design-vector offsets, the
robot's design vector, and a small workspace API over the generated functions.

The C lives in ``templates/`` as ``string.Template`` files (``${field}`` placeholders), so it reads
as C: ``controller.h`` is the frame, ``workspace_init.h`` is repeated for every generated function,
and a role that controllers call has its own block ``templates/<role>.h`` (``solve_tip.h``,
``jacobians.h``, ``warm_step.h``). Every offset comes from the model's named layouts.

Fields of the role blocks: ``prefix`` (the library name), ``p_arg`` (the ``p`` parameter, empty
when the design is embedded) and ``set_p`` (the line passing it, empty then too).
"""

from __future__ import annotations

from importlib import resources
from string import Template

import casadi as ca

from ..description.robot import TUBE_PARAMETERS
from ..layout.validity import REASONS, InvalidInput
from ..models.base import ShapeModel
from ..numerics.status import SolveStatus
from .settings import CodegenSettings

_TEMPLATES = resources.files(__package__) / "templates"


def define_lines(prefix: str, kind: str, intro: str, entries) -> list[str]:
    """``#define <PREFIX>_<KIND>_<NAME> <value>  /* <comment> */`` for (name, value, comment) entries,
    after a one-line ``intro`` comment."""
    up = prefix.upper()
    return [f"/* {intro} */"] + [f"#define {up}_{kind}_{name} {int(value)}  /* {comment} */"
                                 for name, value, comment in entries]


def status_defines(prefix: str) -> list[str]:
    """The status codes (``numerics.status.SolveStatus``, ABI: never renumbered) with their reasons."""
    return define_lines(prefix, "STATUS", "status output (a double holding one of these integers):",
                        [(s.name, s, s.reason) for s in SolveStatus])


def validity_defines(prefix: str) -> list[str]:
    """The invalid-input bits (``layout.validity.InvalidInput``) with their rules."""
    return define_lines(prefix, "INVALID", "invalid_input_bits output (a double holding an OR of these):",
                        [(b.name, b, REASONS[b]) for b in InvalidInput])


def template(file: str) -> Template:
    """A template of ``templates/``."""
    return Template((_TEMPLATES / file).read_text())


def has_block(role: str) -> bool:
    """Whether controllers get a call block for ``role`` (a file ``templates/<role>.h``)."""
    return (_TEMPLATES / f"{role}.h").is_file()


def _load_offsets(model: ShapeModel) -> dict:
    """The w offsets of the header, from ``model.load_layout``. The macros are affine in the tube
    and slot index, with the tip forces first."""
    layout = model.load_layout
    if layout.tip_force(0).start != 0:
        raise ValueError("the controller header expects the tip forces at the start of w")
    return {
        "tip_force_stride": layout.tip_force(1).start - layout.tip_force(0).start,
        "tip_moment": layout.tip_moment.start,
        "slots": layout.slot_position(0),
        "slot_stride": layout.slot_position(1) - layout.slot_position(0),
        "distributed": layout.distributed.start,
        "gravity": layout.gravity.start,
    }


def _fields(model: ShapeModel, prefix: str, settings: CodegenSettings) -> dict:
    design = model.design_layout
    if settings.specialize:
        p_line = " *   (design parameters embedded: this library is specialized to one robot)"
    else:
        p_line = f" *   p  [{design.size}] design vector, {design.width} per tube ({', '.join(TUBE_PARAMETERS)})"
    return {
        "prefix": prefix, "PREFIX": prefix.upper(), "model": model.name, "casadi": ca.__version__,
        "n_tubes": model.n_tubes, "n_q": 2 * model.n_tubes, "n_w": model.load_layout.size, "n_p": design.size,
        "n_z": model.n_unknowns, "n_slots": model.load_layout.point_force_slots, "p_line": p_line,
        "tolerance": f"{settings.tolerance:g}", "tolerance_value": repr(settings.tolerance),
        "max_iter": settings.max_iter, "specialized": int(settings.specialize),
        "tube_parameters": ", ".join(TUBE_PARAMETERS), "p_width": design.width,
        "design": ", ".join(f"{v:.17g}" for v in model.robot.design_vector()),
        "p_arg": "" if settings.specialize else "const double *p, ",
        "set_p": "" if settings.specialize else "  ws->arg[i++] = p;\n",
        "status_defines": "\n".join(status_defines(prefix)),
        "validity_defines": "\n".join(validity_defines(prefix)),
        **_load_offsets(model),
    }


def controller_header(model: ShapeModel, prefix: str, functions: dict[str, str], settings: CodegenSettings) -> str:
    """The header text for the library ``prefix``; ``functions``: role -> C symbol of every
    function controllers get a workspace for."""
    fields = _fields(model, prefix, settings)
    inits = [template("workspace_init.h").substitute(fields, role=role, function=symbol)
             for role, symbol in functions.items()]
    calls = [template(f"{role}.h").substitute(fields) for role in functions if has_block(role)]
    return template("controller.h").substitute(fields, workspace_init="\n".join(inits), calls="\n".join(calls))
