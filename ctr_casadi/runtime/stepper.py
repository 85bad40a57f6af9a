"""The controller step from Python: ``WarmStepper`` calls ``<name>_warm_step`` through ctypes and
carries the unknowns z and the shooting Jacobian J from one call to the next without a copy.

Two complete output sets A and B and two pointer tables are preallocated: call k reads (z0, J0)
from the set call k-1 wrote and writes the other one. So a step is the copy of q (and of w, if
given) and one foreign call, and an output never aliases an input (which the generated code
requires).
"""

from __future__ import annotations

import ctypes
from typing import NamedTuple

import numpy as np

from ..models.solution import LazySolution
from ..numerics.status import SolveStatus
from .ctypes_api import CompiledFunction, pointer_tables

#: Status by its numeric value (an indexed tuple: the enum's own lookup costs more than the step's
#: Python part otherwise does).
_STATUS_BY_VALUE = tuple(SolveStatus(k) for k in range(max(SolveStatus) + 1))


class WarmStep(NamedTuple):
    """One warm step's result. The arrays are views of the stepper's buffers: valid until the
    next step (copy what you keep)."""

    z: np.ndarray
    """(n_z,) unknowns at the result (the next step starts from them)."""
    tip_position: np.ndarray
    """(3,) tip position [m]."""
    tip_rotation: np.ndarray
    """(3, 3) tip rotation."""
    jacobian: np.ndarray
    """(n_z, n_z) the carried shooting Jacobian (fresh after stage 1 or 2)."""
    converged: bool
    """max|residual| <= tolerance at ``z`` and everything finite."""
    stage: int
    """0: chord steps with the carried J; 1: a fresh Jacobian, then chord steps; 2: the full solve
    from the guess; 3: the cold solve from z = 0 (after stage 2 failed: e.g. the robot snapped, a
    converged stage 3 may lie on another branch)."""
    residual_norm: float
    """Max-abs residual at ``z`` [1/m]."""
    chord_steps: int
    """Chord steps of the stage that returned (-1 for stages 2 and 3)."""
    status: SolveStatus = SolveStatus.CONVERGED
    """Why the step ended (``converged`` is ``status is CONVERGED``)."""


class WarmStepper:
    """Repeated ``<name>_warm_step`` calls carrying (z, J); made by ``GeneratedModel.stepper``.

    ``step(q[, w])`` takes the actuation vector [alpha | beta] (2n,) of a valid actuation (no
    check on this path: validate with ``Actuation.validate_for`` or
    ``ctr_casadi.description.robot.validate_actuations``) and optionally a new load vector w;
    returns a ``WarmStep``. ``reset(z, J)`` restarts from a guess. Not thread-safe: one
    stepper per thread (they may share one ``GeneratedModel``).
    """

    def __init__(self, function: CompiledFunction, w: np.ndarray, p: np.ndarray | None = None,
                 z0=None, J0=None, graph: CompiledFunction | None = None, model=None):
        self.function = f = function
        self._graph, self._model = graph, model
        self._p = None if p is None else np.array(p, dtype=float)
        self._workspace = ws = f.workspace()  # iw, w, the memory id, and the q / w / p buffers
        self.q = ws.inputs[f.index_in("q")]
        self.w = ws.inputs[f.index_in("w")]
        self.w[:] = w
        if "p" in f.name_in:
            ws.inputs[f.index_in("p")][:] = p
        i_z0, i_J0 = f.index_in("z0"), f.index_in("J0")
        o_z, o_J = f.index_out("z"), f.index_out("jacobian")
        self._sets = [[np.zeros(s.nnz) for s in f.sparsity_out] for _ in range(2)]
        self._calls, self._views = [], []
        for k in range(2):
            arg, res = pointer_tables(f)
            for i in range(f.n_in):
                arg[i] = ws.inputs[i].ctypes.data
            previous, own = self._sets[1 - k], self._sets[k]
            arg[i_z0], arg[i_J0] = previous[o_z].ctypes.data, previous[o_J].ctypes.data
            for i, buffer in enumerate(own):
                res[i] = buffer.ctypes.data
            self._calls.append((arg, res, (ctypes.addressof(arg), ctypes.addressof(res), ws.iw.ctypes.data,
                                           ws.w.ctypes.data, ws.mem)))
            self._views.append(self._output_views(own))
        self._scalars = [tuple(own[f.index_out(name)] for name in ("converged", "stage", "residual_norm", "chord_steps",
                                                                 "status"))
                         for own in self._sets]
        self._o_z, self._o_J = o_z, o_J
        self._eval = f.eval
        self._current = 1  # the set holding the latest (z, J); the next call writes the other one
        self.reset(z0, J0)

    def _output_views(self, outputs: list) -> tuple:
        """(z, tip_position, tip_rotation, jacobian) as views of one output set (all dense)."""
        f = self.function
        views = []
        for name in ("z", "tip_position", "tip_rotation", "jacobian"):
            i = f.index_out(name)
            view = f.sparsity_out[i].dense(outputs[i])
            view = view.reshape(-1) if view.shape[1] == 1 and name != "jacobian" else view
            if outputs[i].size and not np.shares_memory(view, outputs[i]):
                raise RuntimeError(f"output {name} of {f.symbol} is not dense")
            views.append(view)
        return tuple(views)

    def reset(self, z=None, J=None) -> None:
        """Start the next step from ``z`` (default zeros) with ``J`` (default zeros: stage 0 then
        fails at once and the step takes a fresh Jacobian)."""
        latest = self._sets[self._current]
        latest[self._o_z][:] = 0.0 if z is None else np.asarray(z, dtype=float).ravel()
        latest[self._o_J][:] = 0.0 if J is None else np.asarray(J, dtype=float).reshape(-1, order="F")

    def step(self, q, w=None) -> WarmStep:
        """One warm step at actuation vector ``q`` (and load vector ``w`` from now on, if given)."""
        k = self.run(q, w)
        converged, stage, norm, chord, status = self._scalars[k]
        return WarmStep(*self._views[k], bool(converged[0] > 0.5), int(stage[0]), float(norm[0]), int(chord[0]),
                        _STATUS_BY_VALUE[int(status[0])])

    def run(self, q, w=None) -> int:
        """``step`` without building its result: the index of the output set written (read it with
        ``outputs``). For callers that copy what they keep anyway (``codegen.backend``)."""
        self.q[:] = q
        if w is not None:
            self.w[:] = w
        k = 1 - self._current
        if self._eval(*self._calls[k][2]):
            raise RuntimeError(f"{self.function.symbol} returned a nonzero status")
        self._current = k
        return k

    def outputs(self, k: int) -> tuple:
        """((z, tip_position, tip_rotation, jacobian) views, (converged, stage, residual_norm,
        chord_steps, status) one-element buffers) of output set ``k``."""
        return self._views[k], self._scalars[k]

    @property
    def latest(self) -> WarmStep:
        """The latest step's result (views, as ``step`` returns them)."""
        converged, stage, norm, chord, status = self._scalars[self._current]
        return WarmStep(*self._views[self._current], bool(converged[0] > 0.5), int(stage[0]), float(norm[0]),
                        int(chord[0]), _STATUS_BY_VALUE[int(status[0])])

    def solution(self, actuation=None, loads=None) -> LazySolution:
        """The latest step as a ``Solution`` (a ``LazySolution``): z and the tip pose copied now,
        the state arrays from the compiled graph at copies of (z, q, w, p) when first read.
        ``actuation`` and ``loads`` are only recorded (pass the ones the step was made with, e.g.
        for ``GeneratedModel.tip_jacobians``). Strategy "warm-step-<stage>" (0-3), or "failed"."""
        if self._graph is None or self._model is None:
            raise ValueError("this stepper was made without the library's graph: use GeneratedModel.stepper")
        latest = self.latest
        z, q, w = latest.z.copy(), self.q.copy(), self.w.copy()
        return LazySolution.deferred(
            graph_states(self._graph, z=z, q=q, w=w, p=self._p), self._model.state_fields, model=self._model.name,
            tip_position=latest.tip_position.copy(), tip_rotation=np.array(latest.tip_rotation),
            converged=latest.converged, residual_norm=latest.residual_norm, iterations=-1, unknowns=z,
            status=latest.status,
            strategy=f"warm-step-{latest.stage}" if latest.converged else "failed", actuation=actuation, loads=loads)


def graph_states(graph: CompiledFunction, **inputs):
    """A callable that evaluates the compiled graph's ``states`` at ``inputs`` (by name, arrays
    the caller will not change; ``p`` ignored by a specialized graph) on the calling thread's
    workspace, and returns a copy of the (dense) state matrix."""
    slots = [(graph.index_in(name), inputs[name]) for name in graph.name_in]
    index = graph.index_out("states")

    def states() -> np.ndarray:
        workspace = graph.local()
        for i, value in slots:
            workspace.inputs[i][:] = value
        workspace.run()
        return np.array(workspace.out(index))

    return states
