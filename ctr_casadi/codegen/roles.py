"""What goes into a library: role ("solve", "solve_tip", ["jacobians"], ["warm_step"]) -> the
CasADi Function of that role, before the library prefix names it in C.

A new generated function gets a role here, a template block ``templates/<role>.h`` if
controllers call it (``header.py``), and nothing else: ``generate`` builds, hashes and compiles
whatever this returns.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..analysis.jacobians import tip_jacobian_function
from ..models.base import ShapeModel
from .settings import CodegenSettings
from .solve import solve_functions
from .warm_step import warm_step_function


def specialized_function(function: ca.Function, design: np.ndarray) -> ca.Function:
    """``function(q, w, p, z)`` with p fixed to ``design``: inputs (q, w, z)."""
    q, w, z = (ca.MX.sym(function.name_in(k), function.sparsity_in(k)) for k in (0, 1, 3))
    out = function(q, w, ca.DM(design), z)
    out = out if isinstance(out, (list, tuple)) else [out]
    return ca.Function(
        function.name() + "_spec", [q, w, z], list(out),
        [function.name_in(k) for k in (0, 1, 3)], function.name_out(),
    )


def generated_function_roles(model: ShapeModel, settings: CodegenSettings) -> dict[str, ca.Function]:
    """Role ("solve", "solve_tip", ["jacobians"], ["warm_step"]) -> Function of the library."""
    solves = solve_functions(model, settings)
    functions = {"solve": solves["solve"], "solve_tip": solves["solve_tip"]}
    if settings.with_jacobians:
        jacobians = tip_jacobian_function(model, settings.tip_jacobian_directions)
        if settings.specialize:
            jacobians = specialized_function(jacobians, model.robot.design_vector())
        functions["jacobians"] = jacobians
    if settings.with_warm_step:
        functions["warm_step"] = warm_step_function(model, settings)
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
