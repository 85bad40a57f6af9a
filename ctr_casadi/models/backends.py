"""The hook through which a backend serves a model's solves: ``ShapeModel.solve``,
``ShapeModel.stability`` and ``analysis.jacobians.tip_jacobians`` ask the registered backend.

The models do not import ``codegen`` (layering, ``tests/test_architecture.py``): ``codegen``
registers its backend here when it is imported (``ctr_casadi.codegen.backend``; importing
``ctr_casadi`` imports it). A backend is any object with the three methods of
``CompiledBackend``. Its solve answers every model with unknowns (from the compiled library, or
the same solve Function evaluated in the VM) and returns None only for a model without unknowns;
the two Jacobians may decline (None: no compiled library), and the caller then evaluates the
model's graph in the VM.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class CompiledBackend(Protocol):
    """What ``register`` accepts."""

    def solve(self, model, actuation, loads, guess, robot):
        """A ``Solution`` of ``model.solve(actuation, loads, guess, robot)``, or None to decline."""

    def shooting_jacobian(self, model, solution, robot):
        """d residual / d z at a ``solution`` (its unknowns, actuation, loads; ``robot`` as in
        ``ShapeModel.stability``) as a numpy array, or None to decline."""

    def tip_jacobians(self, model, solution, robot):
        """(jacobian_actuation, compliance) at a converged ``solution``, or None to decline."""


_registered: list = []


def register(backend: CompiledBackend | None) -> None:
    """Make ``backend`` the one the models ask (None: none, the VM always)."""
    _registered[:] = [] if backend is None else [backend]


def registered() -> CompiledBackend | None:
    """The registered backend, or None."""
    return _registered[0] if _registered else None


def compiled_solve(model, actuation, loads, guess, robot):
    """The registered backend's solve, or None (then the caller solves in the VM)."""
    return _registered[0].solve(model, actuation, loads, guess, robot) if _registered else None


def shooting_jacobian(model, solution, robot=None) -> np.ndarray:
    """d residual / d z at ``solution``: from the registered backend, else the model's graph in
    the VM."""
    jacobian = _registered[0].shooting_jacobian(model, solution, robot) if _registered else None
    if jacobian is None:
        q, w, p = model.encode(solution.actuation, solution.loads, robot)
        jacobian = np.asarray(model.shooting_jacobian_function(solution.unknowns, q, w, p), dtype=float)
    return jacobian


def compiled_tip_jacobians(model, solution, robot):
    """The registered backend's tip Jacobians, or None."""
    return _registered[0].tip_jacobians(model, solution, robot) if _registered else None
