"""The controller header ``<name>_controller.h``: sizes, load-vector and design-vector offsets, the
design vector where one belongs (``design_block``), and a small workspace API over the generated
functions.

The C lives in ``templates/`` as ``string.Template`` files (``${field}`` placeholders), so it reads
as C: ``controller.h`` is the frame, ``workspace_init.h`` is repeated for every generated function,
and a role that controllers call has its own block ``templates/<role>.h`` (``solve_tip.h``,
``jacobians.h``, ``warm_step.h``; ``solve.h``, the full solve with the backbone states, only in an
exported header: the cached one leaves the Python-only roles out). Every offset comes from the
model's named layouts. The cached header claims no design vector (the library serves every
robot of its shape); an export's header carries its robot's (``design_block``).

Fields of the role blocks: ``prefix`` (the library name), ``p_arg`` (the ``p`` parameter, empty
when the design is embedded) and ``set_p`` (the line passing it, empty then too).
"""

from __future__ import annotations

import textwrap
from importlib import resources
from string import Template

import casadi as ca

from ..description.robot import TUBE_PARAMETERS
from ..layout.validity import REASONS, InvalidInput
from ..models.base import ShapeModel
from ..numerics.status import SolveStatus
from ..policy.settings import CodegenSettings
from ..policy.pieces import output_names
from ..policy.warm_step import warm_step_bound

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


def _state_fields(model: ShapeModel) -> dict:
    """The state-matrix rows (``model.state_layout``) and the solve's output indices of the full
    solve's block (``templates/solve.h``)."""
    layout, graph = model.state_layout, model.graph
    names = output_names(graph) + ["load_continuation", "status", "invalid_input_bits"]
    return {
        "n_nodes": graph.sparsity_out(graph.index_out("states")).size2(), "state_rows": layout.size,
        "state_s": layout.arc_length.start, "state_position": layout.position.start,
        "state_frame": layout.frame.start, "state_moment": layout.moment.start,
        "state_theta": layout.twist_angle.start, "state_tau": layout.torsion.start,
        **{f"i_{name}": names.index(name) for name in ("z", "tip_position", "tip_rotation", "states", "residual_norm",
                                                       "converged", "load_continuation", "status",
                                                       "invalid_input_bits")},
    }


def design_block(model: ShapeModel, prefix: str, settings: CodegenSettings, embed: bool) -> str:
    """The ``<prefix>_design`` array of the header: the design a specialized library embeds; with
    ``embed`` (an export) the model's design vector for the caller to pass as p; else nothing (a
    cached library serves every robot of its shape: it claims no design)."""
    values = ", ".join(f"{v:.17g}" for v in model.robot.design_vector())
    array = f"static const double {prefix}_design[{model.design_layout.size}] = {{{values}}};\n"
    if settings.specialize:
        return "/* the design vector embedded in this specialized library (p is not an input) */\n" + array
    if not embed:
        return (f"/* p is a run-time input: this library serves every robot of {model.n_tubes} tubes "
                "(no design vector here; ctr_casadi.codegen.export writes one) */\n")
    return (f"/* The design vector of the exported robot{' ' + repr(model.robot.name) if model.robot.name else ''}, "
            "the p to pass. p is a run-time input of every function:\n"
            f" * a caller may pass another design vector of the same layout ({prefix.upper()}_N_P numbers, "
            f"{prefix.upper()}_P(i, j): tube i\n * innermost first, parameter j as above, SI units) "
            "without regenerating the code. */\n" + array)


def _warm_step_bound(settings: CodegenSettings) -> dict:
    """The warm step's worst case (``warm_step.warm_step_bound``) for ``templates/warm_step.h``:
    -1 for both counts when the full-solve fallback is on (no small bound)."""
    bound = warm_step_bound(settings)
    chord = settings.warm_chord_iterations
    if bound is None:
        note = ("-1: no bound here, the full-solve fallback (stage 2: fast_newton, then the load ramp; stage 3: the "
                "same from z = 0) is on; generate with warm_step_full_solve=False for one.")
        counts = (-1, -1)
    else:
        note = (f"at most 2 chord stages x ({chord} chord steps + 1) residuals and 1 fresh Jacobian: no full-solve "
                "fallback (warm_step_full_solve=False), a miss returns status ITERATION_LIMIT (or NON_FINITE), never "
                "an unbounded solve.")
        counts = bound
    text = (f"Worst case of one warm step call in model evaluations, {note} A residual evaluation costs about "
            "one <name>_graph call, a Jacobian about one <name>_shooting_jacobian call.")
    comment = "\n".join(textwrap.wrap(text, 96, initial_indent="/* ", subsequent_indent="   ")) + " */"
    return {"warm_max_residuals": counts[0], "warm_max_jacobians": counts[1], "warm_bound_comment": comment}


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
        "p_arg": "" if settings.specialize else "const double *p, ",
        "set_p": "" if settings.specialize else "  ws->arg[i++] = p;\n",
        "status_defines": "\n".join(status_defines(prefix)),
        "validity_defines": "\n".join(validity_defines(prefix)),
        **_load_offsets(model), **_state_fields(model), **_warm_step_bound(settings),
    }


def controller_header(model: ShapeModel, prefix: str, functions: dict[str, str], settings: CodegenSettings,
                      embed_design: bool = False) -> str:
    """The header text for the library ``prefix``; ``functions``: role -> C symbol of every
    function controllers get a workspace for; ``embed_design``: write the model's design vector
    as ``<prefix>_design`` (``design_block``: an export does, the cached header does not)."""
    fields = _fields(model, prefix, settings)
    fields["design_block"] = design_block(model, prefix, settings, embed_design)
    inits = [template("workspace_init.h").substitute(fields, role=role, function=symbol)
             for role, symbol in functions.items()]
    calls = [template(f"{role}.h").substitute(fields) for role in functions if has_block(role)]
    return template("controller.h").substitute(fields, workspace_init="\n".join(inits), calls="\n".join(calls))
