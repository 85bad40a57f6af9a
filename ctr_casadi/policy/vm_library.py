"""The solve policy in CasADi's virtual machine: where no library is compiled (backend "vm", no C
compiler), ``model.solve`` evaluates the very Function the C is generated from
(``policy.solve.solve_functions``: validation, fast_newton, the load ramp, the coarse twin and
its polish, the judgement), so both backends follow one policy, written once, and agree on every
status (``tests/policy/test_vm_library.py``).

``VMLibrary`` has the methods of ``served_library.ModelLibrary`` that the backend calls (``solve``,
``judge_point``, ``point``), without a warm step: a guessed solve is the solve Function with
``cold_start`` = 0. The stability certificate is evaluated on the model's graph in the VM, in the
same forward sweep as the shooting Jacobian (``models.certificate.evaluate_states_jacobian``).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ..models.base import ShapeModel
from ..models.certificate import certificate, evaluate_states_jacobian
from ..numerics.status import SolveStatus
from .settings import CodegenSettings
from .solve import solve_functions

#: Outputs of ``<name>_solve`` that are not model extras of a ``Solution``.
_NOT_EXTRAS = ("z", "backbone", "residual_norm", "converged", "load_continuation", "status", "invalid_input_bits",
               "solves", "fold_load_fraction")


def strategy_of(load_continuation: float, status: SolveStatus) -> str:
    """``Solution.strategy`` of a generated solve (VM or C) from its ``load_continuation`` output
    and status: "fast-newton" (0: the direct solve answered), "fast-newton+load-continuation" (1:
    the load ramp did), "fast-newton+rotation+load-continuation" (2: the tube rotations were
    ramped in first), with "+snap" when the ramp snapped past a fold (status SNAPPED); "failed"
    (any other status than CONVERGED and SNAPPED)."""
    if status not in (SolveStatus.CONVERGED, SolveStatus.SNAPPED):
        return "failed"
    if load_continuation > 1.5:
        path = "fast-newton+rotation+load-continuation"
    else:
        path = "fast-newton+load-continuation" if load_continuation > 0.5 else "fast-newton"
    return path + ("+snap" if status is SolveStatus.SNAPPED else "")


class VMLibrary:
    """One model's solve Function evaluated in the VM (module docstring)."""

    warm = False
    """No warm step: a guessed solve is the full solve from the guess."""

    def __init__(self, model: ShapeModel, settings: CodegenSettings):
        self.model, self.settings = model, settings
        self.function = solve_functions(model, settings)["solve"]
        # CasADi's rootfinders are not safe to call from several threads at once
        self._lock = threading.Lock()

    def solve(self, actuation, loads, guess, robot):
        """The generated solve of (actuation, loads) from ``guess`` (None: ``cold_start`` = 1) for
        ``robot`` (None: the model's), as a ``Solution`` judged by its own det-sign test (the
        backend adds the certificate)."""
        model = self.model
        q, w, p = model.encode(actuation, loads, robot)
        z0 = model.default_guess(q, w, p) if guess is None else model._check_guess(guess)
        start = time.perf_counter()
        with self._lock:
            out = self.function.call({"q": q, "w": w, "p": p, "z0": z0, "cold_start": float(guess is None)})
        elapsed = time.perf_counter() - start
        status = SolveStatus(int(out["status"]))
        converged, continued = status is SolveStatus.CONVERGED, float(out["load_continuation"])
        outputs = {name: np.asarray(value) for name, value in out.items() if name not in _NOT_EXTRAS}
        return model.solution_from_outputs(
            outputs, np.asarray(out["z"], dtype=float).ravel(), converged=converged, status=status,
            residual_norm=float(out["residual_norm"]), iterations=int(out["solves"]),
            stable={SolveStatus.CONVERGED: True, SolveStatus.SNAPPED: True, SolveStatus.UNSTABLE: False}.get(status),
            strategy=strategy_of(continued, status), load_continuation=continued > 0.5, solve_time_s=elapsed,
            fold_load_fraction=float(out["fold_load_fraction"]),
            actuation=actuation, loads=loads)

    def point(self, solution, robot):
        """(z, q, w, p) of a solution (``robot``: another design, as in ``ShapeModel.stability``)."""
        q, w, p = self.model.encode(solution.actuation, solution.loads, robot)
        return np.asarray(solution.unknowns, dtype=float).ravel(), q, w, p

    def judge_point(self, z, q, w, p):
        """(shooting Jacobian, stability certificate or None) at unknowns z, from one forward
        sweep of the graph in the VM."""
        states, d_states, jacobian = evaluate_states_jacobian(self.model, z, q, w, p)
        return np.asarray(jacobian, dtype=float), certificate(self.model, z, q, w, p, (states, d_states))
