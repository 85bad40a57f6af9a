"""What goes into a library: role ("solve", "solve_tip", "graph", "shooting_jacobian", ["states_jacobian"],
["jacobians"], ["warm_step"], ["batch_chain"]) -> the CasADi Function of that role, before the library prefix names it in C.

A new generated function gets a role here, a template block ``templates/<role>.h`` if
controllers call it (``header.py``), and nothing else: ``generate`` builds, hashes and compiles
whatever this returns.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..analysis.jacobians import tip_jacobian_function
from ..models.base import ShapeModel
from ..models.certificate import field_basis, jacobi_expressions
from ..policy.batch_chain import batch_chain_function
from ..policy.settings import CodegenSettings
from ..policy.pieces import design_input, function_prefix, rootfinder
from ..policy.solve import solve_functions
from ..policy.warm_step import warm_step_function

#: Roles that are for Python callers only: controllers get no workspace for them in the header
#: (the full solve's state matrix, the model graph, the shooting Jacobian the Python backend's
#: stability check reads, the Jacobi fields its stability certificate reads, the batch chain's
#: large work memory).
PYTHON_ONLY_ROLES = ("solve", "graph", "shooting_jacobian", "states_jacobian", "batch_chain")


def specialized_function(function: ca.Function, design: np.ndarray) -> ca.Function:
    """``function(q, w, p, z)`` with p fixed to ``design``: inputs (q, w, z)."""
    q, w, z = (ca.MX.sym(function.name_in(k), function.sparsity_in(k)) for k in (0, 1, 3))
    out = function(q, w, ca.DM(design), z)
    out = out if isinstance(out, (list, tuple)) else [out]
    return ca.Function(
        function.name() + "_spec", [q, w, z], list(out),
        [function.name_in(k) for k in (0, 1, 3)], function.name_out(),
    )


def graph_function(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """``<model>_graph(z, q, w, [p]) -> the graph's outputs``: the model's graph alone, e.g. for
    the state matrix of a warm step's result on demand (p embedded when specialized)."""
    graph = model.graph
    z, q, w, p = (ca.MX.sym(graph.name_in(k), graph.sparsity_in(k)) for k in range(4))
    inputs = [z, q, w] + ([] if settings.specialize else [p])
    return ca.Function(function_prefix(model, settings) + "_graph", inputs,
                       graph.call([z, q, w, design_input(model, settings, p)]),
                       graph.name_in()[:len(inputs)], graph.name_out())


def shooting_jacobian_function(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """``<model>_shooting_jacobian(z, q, w, [p]) -> jacobian``: d residual / d z (dense), the
    rootfinder's own Jacobian Function (the same C as the solve's and the warm step's); what
    ``ShapeModel.stability`` evaluates through the compiled backend (``backend``)."""
    jacobian_and_residual = rootfinder(model, settings).get_function("jac_g_x")
    graph = model.graph
    z, q, w, p = (ca.MX.sym(graph.name_in(k), graph.sparsity_in(k)) for k in range(4))
    inputs = [z, q, w] + ([] if settings.specialize else [p])
    jacobian = ca.densify(jacobian_and_residual(z, q, w, design_input(model, settings, p))[0])
    return ca.Function(function_prefix(model, settings) + "_shooting_jacobian", inputs, [jacobian],
                       graph.name_in()[:len(inputs)], ["jacobian"])


def states_jacobian_function(model: ShapeModel, settings: CodegenSettings) -> ca.Function:
    """``<model>_states_jacobian(z, q, w, [p]) -> (states, jacobian)``: the state matrix and
    d [residual; vec(states)] / dz, dense, one forward sweep over the z directions
    (``models.certificate.jacobi_expressions``, the VM's own expressions): the Jacobi fields the
    compiled backend's stability certificate reads (``backend``)."""
    graph = model.graph
    z, q, w, p = (ca.MX.sym(graph.name_in(k), graph.sparsity_in(k)) for k in range(4))
    inputs = [z, q, w] + ([] if settings.specialize else [p])
    return ca.Function(function_prefix(model, settings) + "_states_jacobian", inputs,
                       list(jacobi_expressions(model, z, q, w, design_input(model, settings, p))),
                       graph.name_in()[:len(inputs)], ["states", "jacobian"])


def generated_function_roles(model: ShapeModel, settings: CodegenSettings) -> dict[str, ca.Function]:
    """Role ("solve", "solve_tip", "graph", ["shooting_jacobian"], ["states_jacobian"], ["jacobians"],
    ["warm_step"], ["batch_chain"]) -> Function of the library ("shooting_jacobian" if the model has
    unknowns, "states_jacobian" if it also has a stability certificate: ``field_basis``)."""
    solves = solve_functions(model, settings)
    functions = {"solve": solves["solve"], "solve_tip": solves["solve_tip"], "graph": graph_function(model, settings)}
    if model.n_unknowns:
        functions["shooting_jacobian"] = shooting_jacobian_function(model, settings)
        if field_basis(model, model.robot.design_vector()) is not None:
            functions["states_jacobian"] = states_jacobian_function(model, settings)
    if settings.with_jacobians:
        jacobians = tip_jacobian_function(model, settings.tip_jacobian_directions)
        if settings.specialize:
            jacobians = specialized_function(jacobians, model.robot.design_vector())
        functions["jacobians"] = jacobians
    if settings.with_warm_step:
        functions["warm_step"] = warm_step_function(model, settings)
    if settings.with_batch_chain and model.n_unknowns:
        functions["batch_chain"] = batch_chain_function(model, settings)
    return functions


def generated_functions(model: ShapeModel, settings: CodegenSettings) -> list[ca.Function]:
    """Every Function that goes into the library, named as in C (before the library prefix)."""
    return list(generated_function_roles(model, settings).values())


def named_for_c(functions: dict[str, ca.Function], prefix: str) -> dict[str, ca.Function]:
    """The same Functions renamed ``<prefix>_<role>``: their C symbols."""
    named = {}
    for role, f in functions.items():
        args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
        named[role] = ca.Function(f"{prefix}_{role}", args, f.call(args), f.name_in(), f.name_out())
    return named
