"""Calling a compiled library from Python: ``GeneratedModel`` loads its functions through
``casadi.external`` and returns the same ``Solution`` as ``model.solve``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..description.loads import Loads
from ..description.robot import Actuation, Robot
from ..models.base import ShapeModel
from ..models.solution import Solution
from .build import Build
from .settings import CodegenSettings


@dataclass
class GeneratedModel:
    """A compiled library of a model's solve; call it through ``casadi.external``."""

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
    """Role ("solve", "solve_tip", ["jacobians"], ["warm_step"]) -> C symbol."""

    def __post_init__(self):
        self._externals = {}

    @classmethod
    def from_build(cls, model: ShapeModel, build: Build, settings: CodegenSettings,
                   function_names: dict) -> "GeneratedModel":
        """The library of a published ``build`` (timings and size from its ``build.json``)."""
        return cls(model, build.name, build.directory, build.library, build.source, build.header,
                   build.controller_header, settings, rebuilt=build.rebuilt,
                   compile_time_s=build.info["compile_time_s"], generation_time_s=build.info["generation_time_s"],
                   c_size_bytes=build.info["c_size_bytes"], function_names=function_names)

    def function(self, role: str) -> ca.Function:
        """The external Function of ``role`` (a key of ``function_names``)."""
        if role not in self.function_names:
            raise ValueError(f"role must be one of {sorted(self.function_names)}, got {role!r}")
        if role not in self._externals:
            self._externals[role] = ca.external(self.function_names[role], str(self.library))
        return self._externals[role]

    @property
    def specialized(self) -> bool:
        return self.settings.specialize

    def _inputs(self, actuation: Actuation, loads: Loads | None, guess, robot: Robot | None):
        if self.specialized and robot is not None:
            raise ValueError("robot cannot be changed: this library embeds its robot's design parameters")
        q, w, p = self.model.encode(actuation, loads, robot)
        z0 = self.model.default_guess(q, w, p) if guess is None else self.model._check_guess(guess)
        args = [q, w, z0] if self.specialized else [q, w, p, z0]
        return q, w, p, args

    def solve(self, actuation: Actuation, loads: Loads | None = None, guess=None, robot: Robot | None = None) -> Solution:
        """Solve in generated C; returns the same ``Solution`` as ``model.solve``.

        ``iterations`` is -1: fast_newton does not report its iteration count. No continuation
        is attempted: a failed solve comes back with ``converged=False`` and strategy "failed".
        """
        q, w, p, args = self._inputs(actuation, loads, guess, robot)
        f = self.function("solve")
        start = time.perf_counter()
        out = f.call(args)
        elapsed = time.perf_counter() - start
        named = dict(zip(f.name_out(), out))
        converged = bool(float(named["converged"]) > 0.5)
        strategy = "fast-newton+load-continuation" if float(named["load_continuation"]) > 0.5 else "fast-newton"
        return self.model.solution_from_outputs(
            named, named["z"], skip=("z", "backbone", "residual_norm", "converged", "load_continuation"),
            converged=converged, residual_norm=float(named["residual_norm"]), iterations=-1,
            strategy=strategy if converged else "failed", solve_time_s=elapsed, actuation=actuation, loads=loads,
        )

    def tip_jacobians(self, solution: Solution, robot: Robot | None = None):
        """(jacobian_actuation 6x2n, compliance 6x6) from the generated C; fills ``solution``."""
        if not self.settings.with_jacobians:
            raise ValueError("this library was generated with with_jacobians=False")
        if not solution.converged:
            raise ValueError("solution must be converged: implicit-function derivatives need a root")
        q, w, p, args = self._inputs(solution.actuation, solution.loads, solution.unknowns, robot)
        jac, comp = (np.asarray(v) for v in self.function("jacobians").call(args))
        solution.jacobian_actuation, solution.compliance = jac, comp
        return jac, comp
