"""Calling a compiled library from Python: ``GeneratedModel``.

Its solves, tip Jacobians and warm steps call the library through ``ctypes`` (``ctypes_api``):
one ``CompiledFunction`` per role, opened on first use, and one ``Workspace`` per role and
thread, so one ``GeneratedModel`` can serve several threads at once. ``solve`` returns the same
``Solution`` as ``model.solve``, with its state arrays unpacked only when first read
(``LazySolution``); ``stepper`` gives the controller step that carries z and J between calls
(``stepper.WarmStepper``). ``function(role)`` still gives a ``casadi.external`` for callers that
need a CasADi Function (to map it, or embed it in another graph).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import casadi as ca
import numpy as np

from ..description.loads import Loads
from ..description.robot import Actuation, Robot, validate_actuations
from ..models.base import ShapeModel, add_derived_extras
from ..models.solution import LazySolution, Solution
from ..numerics.status import SolveStatus
from .ctypes_api import CompiledFunction, Workspace
from ..policy.settings import CodegenSettings
from .stepper import WarmStepper
from ..policy.vm_library import strategy_of

#: Outputs of ``<name>_solve`` that are not model extras.
_SOLVE_OUTPUTS = ("z", "tip_position", "tip_rotation", "backbone", "states", "residual_norm", "converged",
                  "load_continuation", "status", "invalid_input_bits", "solves", "fold_load_fraction")


class TipSolve(NamedTuple):
    """``GeneratedModel.solve_tip``'s result (copies)."""

    z: np.ndarray
    tip_position: np.ndarray
    tip_rotation: np.ndarray
    residual_norm: float
    converged: bool
    status: SolveStatus = SolveStatus.CONVERGED
    invalid_input_bits: int = 0


@dataclass
class GeneratedModel:
    """A compiled library of a model's solve, called through ctypes (module docstring)."""

    model: ShapeModel
    name: str
    directory: Path
    library: Path
    source: Path
    header: Path
    controller_header: Path
    settings: CodegenSettings
    rebuilt: bool
    """True if this call generated, compiled and published the library; False if a published build
    was reused (found, or published by another process while this one built its own)."""
    compile_time_s: float
    """Compiler wall time of the (cached or fresh) build [s]."""
    generation_time_s: float
    """CasADi C generation wall time [s]."""
    c_size_bytes: int
    function_names: dict = field(default_factory=dict)
    """Role ("solve", "solve_tip", "graph", ["jacobians"], ["warm_step"], ["batch_chain"]) -> C symbol."""

    def __post_init__(self):
        self._externals, self._compiled, self._slots = {}, {}, {}
        self._lock = threading.Lock()
        self._design = np.asarray(self.model.robot.design_vector(), dtype=float)
        self._design.setflags(write=False)

    @classmethod
    def from_build(cls, model: ShapeModel, build, settings: CodegenSettings,
                   function_names: dict) -> "GeneratedModel":
        """The library of a published ``build`` (a ``codegen.build.Build``; timings and size from its
        ``build.json``)."""
        return cls(model, build.name, build.directory, build.library, build.source, build.header,
                   build.controller_header, settings, rebuilt=build.rebuilt,
                   compile_time_s=build.info["compile_time_s"], generation_time_s=build.info["generation_time_s"],
                   c_size_bytes=build.info["c_size_bytes"], function_names=function_names)

    def _check_role(self, role: str) -> None:
        if role not in self.function_names:
            raise ValueError(f"role must be one of {sorted(self.function_names)}, got {role!r}")

    def function(self, role: str) -> ca.Function:
        """The ``casadi.external`` Function of ``role`` (a key of ``function_names``)."""
        self._check_role(role)
        with self._lock:
            if role not in self._externals:
                self._externals[role] = ca.external(self.function_names[role], str(self.library))
            return self._externals[role]

    def compiled(self, role: str) -> CompiledFunction:
        """The ctypes ``CompiledFunction`` of ``role`` (opened once, shared by threads; each
        thread calls it through its own ``compiled(role).local()`` workspace)."""
        self._check_role(role)
        with self._lock:
            if role not in self._compiled:
                f = CompiledFunction(self.library, self.function_names[role])
                self._compiled[role] = f
                self._slots[role] = tuple((name, f.index_in(name)) for name in f.name_in)
            return self._compiled[role]

    def evaluate(self, role: str, **inputs) -> Workspace:
        """One call of ``role`` on this thread's workspace with ``inputs`` by name (a ``p`` is
        ignored by a specialized library); returns the workspace (outputs valid until its next
        call)."""
        workspace = self.compiled(role).local()
        buffers = workspace.inputs
        for name, index in self._slots[role]:
            buffers[index][:] = inputs[name]
        workspace.run()
        return workspace

    @property
    def specialized(self) -> bool:
        return self.settings.specialize

    @property
    def design_vector(self) -> np.ndarray:
        """The design vector of the model's robot (read-only)."""
        return self._design

    def _inputs(self, actuation: Actuation, loads: Loads | None, guess, robot: Robot | None):
        """Validated numeric (q, w, p, z0)."""
        if self.specialized and robot is not None:
            raise ValueError("robot cannot be changed: this library embeds its robot's design parameters")
        q, w, p = self.model.encode(actuation, loads, robot)
        z0 = self.model.default_guess(q, w, p) if guess is None else self.model._check_guess(guess)
        return q, w, p, z0

    def solve(self, actuation: Actuation, loads: Loads | None = None, guess=None, robot: Robot | None = None) -> Solution:
        """Solve in generated C; returns the same ``Solution`` as ``model.solve`` (a
        ``LazySolution``: the state arrays are unpacked from the returned state matrix when first
        read).

        ``iterations`` counts the solve's rootfinder calls (fast_newton does not report its
        Newton iterations). The generated fallback is the adaptive load ramp (``policy.ramp``);
        ``status`` is the generated one (``stable`` from it, ``stability_margin`` nan: not
        computed in C); a failed solve comes back with ``converged=False`` and strategy "failed".
        """
        q, w, p, z0 = self._inputs(actuation, loads, guess, robot)
        start = time.perf_counter()
        workspace = self.evaluate("solve", q=q, w=w, p=p, z0=z0, cold_start=float(guess is None))
        elapsed = time.perf_counter() - start
        out = dict(zip(workspace.function.name_out, workspace.outputs))
        converged = bool(out["converged"][0] > 0.5)
        status = SolveStatus(int(out["status"][0]))
        continued = float(out["load_continuation"][0])
        # The state matrix's nonzeros, copied now and scattered into the matrix only when read.
        states, pattern = out["states"].copy(), workspace.function.sparsity_out[workspace.function.index_out("states")]
        extras = add_derived_extras({name: np.array(workspace.out(name)) for name in out if name not in _SOLVE_OUTPUTS})
        return LazySolution.deferred(
            lambda: pattern.dense(states), self.model.state_fields, model=self.model.name,
            tip_position=out["tip_position"].copy(), tip_rotation=np.array(workspace.out("tip_rotation")),
            converged=converged, status=status, residual_norm=float(out["residual_norm"][0]),
            iterations=int(out["solves"][0]),
            stable={SolveStatus.CONVERGED: True, SolveStatus.SNAPPED: True, SolveStatus.UNSTABLE: False}.get(status),
            unknowns=out["z"].copy(), strategy=strategy_of(continued, status), load_continuation=continued > 0.5,
            fold_load_fraction=float(out["fold_load_fraction"][0]), solve_time_s=elapsed,
            actuation=actuation, loads=loads, extras=extras)

    def solve_tip(self, q, w, guess=None) -> TipSolve:
        """``<name>_solve_tip`` on arrays: actuation vector ``q`` [alpha | beta] (checked by the
        rules of ``Actuation.validate_for``), load vector ``w`` (``model.load_layout``), ``guess``
        (default: the model's default guess). The robot is the library's."""
        q = np.asarray(q, dtype=float)
        validate_actuations(q.reshape(1, -1), self.model.robot, what="q")
        w = np.asarray(w, dtype=float)
        if w.shape != (self.model.load_size,):
            raise ValueError(f"w must be a load vector of {self.model.load_size} numbers, got shape {w.shape}")
        z0 = self.model.default_guess(q, w, self._design) if guess is None else self.model._check_guess(guess)
        workspace = self.evaluate("solve_tip", q=q, w=w, p=self._design, z0=z0, cold_start=float(guess is None))
        out = dict(zip(workspace.function.name_out, workspace.outputs))
        return TipSolve(out["z"].copy(), out["tip_position"].copy(), np.array(workspace.out("tip_rotation")),
                        float(out["residual_norm"][0]), bool(out["converged"][0] > 0.5),
                        SolveStatus(int(out["status"][0])), int(out["invalid_input_bits"][0]))

    def tip_jacobians(self, solution: Solution, robot: Robot | None = None):
        """(jacobian_actuation 6x2n, compliance 6x6) from the generated C; fills ``solution``."""
        if not self.settings.with_jacobians:
            raise ValueError("this library was generated with with_jacobians=False")
        if not solution.converged:
            raise ValueError("solution must be converged: implicit-function derivatives need a root")
        q, w, p, z = self._inputs(solution.actuation, solution.loads, solution.unknowns, robot)
        workspace = self.evaluate("jacobians", q=q, w=w, p=p, z=z)
        jac, comp = np.array(workspace.out("jacobian_actuation")), np.array(workspace.out("compliance"))
        solution.jacobian_actuation, solution.compliance = jac, comp
        return jac, comp

    def stepper(self, loads: Loads | None = None, guess=None, jacobian=None, robot: Robot | None = None) -> WarmStepper:
        """A ``WarmStepper`` on ``<name>_warm_step`` under ``loads``, starting from ``guess``
        (default zeros) and ``jacobian`` (default zeros: the first step takes a fresh one)."""
        if not self.settings.with_warm_step:
            raise ValueError("this library was generated with with_warm_step=False")
        if self.specialized and robot is not None:
            raise ValueError("robot cannot be changed: this library embeds its robot's design parameters")
        loads = Loads() if loads is None else loads
        if not isinstance(loads, Loads):
            raise ValueError(f"loads must be a ctr_casadi.Loads or None, got {type(loads).__name__}")
        p = self._design if robot is None else np.asarray(robot.design_vector(), dtype=float)
        z0 = None if guess is None else self.model._check_guess(guess)
        return WarmStepper(self.compiled("warm_step"), self.model.load_layout.encode(loads), p, z0, jacobian,
                           graph=self.compiled("graph"), model=self.model)
