"""The result of one solve, common to every model: ``Solution``, and ``LazySolution``, the same
type with its state arrays unpacked from the state matrix only when first read."""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field
from dataclasses import fields as dataclass_fields
from typing import Callable

import numpy as np

from ..numerics.status import SolveStatus

#: The ``Solution`` fields read off the state matrix (one row per backbone node).
STATE_FIELDS = ("backbone", "arc_length", "frames", "twist_angle", "torsion", "corners")


@dataclass
class Solution:
    """A solved (or honestly unsolved) robot shape. Arrays are numpy, SI units, base frame."""

    model: str
    """Name of the model that produced it ("cosserat", "pcs", "pcc", ...)."""
    tip_position: np.ndarray
    """(3,) position of the robot tip (the innermost tube's tip) [m]."""
    tip_rotation: np.ndarray
    """(3, 3) Bishop frame at the tip; its third column is the tip tangent."""
    backbone: np.ndarray
    """(N, 3) points along the exposed backbone, s = 0 first [m]: the model's nodes and
    ``samples_per_piece`` points on the exact arc between each two (``corners`` are the nodes)."""
    arc_length: np.ndarray
    """(N,) arc length of each backbone point [m]."""
    frames: np.ndarray
    """(N, 3, 3) Bishop frame R_B(s) at each backbone point."""
    twist_angle: np.ndarray
    """(N, n) angle theta_i(s) of each tube's material frame about z_B [rad] (frozen past its tip)."""
    torsion: np.ndarray
    """(N, n) torsion tau_i(s) of each tube [1/m] (frozen past its tip)."""
    converged: bool
    """``status is SolveStatus.CONVERGED`` (set from ``status`` after construction). Converged
    means: the final residual is finite and meets the solver's stopping rule (Newton: max-abs
    residual <= ``SolverSettings.tolerance``; the paper's Lyapunov loop its own rule, so a converged
    Lyapunov solve can have a larger ``residual_norm``) and, where the stability was computed, the
    equilibrium is stable (``stable``)."""
    residual_norm: float
    """Max-abs residual of the final unknowns [1/m]."""
    iterations: int
    """What the solve counted: the generated solve's rootfinder calls (the direct solve, the
    unloaded solves, the load ramp's stages, the polish, the final solve: each at most
    ``SolverSettings.corrector_broyden_iterations`` Broyden residuals and ``max_iter`` or
    ``corrector_max_iter`` Newton iterations), a warm step's chord steps, the Lyapunov loop's
    iterations; 0 for a closed form."""
    unknowns: np.ndarray
    """The solver's unknown vector; pass it as ``guess`` to the next solve."""
    strategy: str = "fast-newton"
    """How the solve got there: "fast-newton" (the direct solve), "fast-newton+load-continuation"
    (the load ramp from the unloaded robot), "warm-step-0" .. "warm-step-3" (a compiled warm
    step's stage), "closed-form" (no unknowns), "lyapunov", or "failed" (not converged: ``status``
    says why); a guessed solve whose root was UNSTABLE and was solved again from the cold path:
    "cold-resolve+<cold strategy>"."""
    solve_time_s: float = 0.0
    """Wall time of the solve [s]."""
    actuation: object = None
    loads: object = None
    corners: np.ndarray | None = None
    """(M, 3) the model's own nodes [m]: piece corners (PCS, PCC) or RK4 steps (Cosserat), with
    the repeats of zero-length segments (unused point-force slots) dropped."""
    extras: dict = field(default_factory=dict)
    """Model-specific outputs (e.g. PCS corner positions)."""
    jacobian_actuation: np.ndarray | None = None
    """(6, 2n) exact d(tip position, tip rotation vector)/d(alpha, beta), or None if not computed
    (``ctr_casadi.jacobians.tip_jacobians`` fills it)."""
    compliance: np.ndarray | None = None
    """(6, 6) exact d(tip position, tip rotation vector)/d(force on tube 0's tip, tip moment),
    or None if not computed."""
    status: SolveStatus | None = None
    """Why the solve ended (``ctr_casadi.numerics.status.SolveStatus``; ``reason`` says it in one
    line). None at construction means: derived from ``converged`` and ``residual_norm``."""
    stable: bool | None = None
    """True if det(d residual / d z) at the unknowns has the sign of the untwisted, unloaded robot's
    (the stable reference branch); None if not computed (see the README: a local test only)."""
    stability_margin: float = float("nan")
    """Smallest singular value of d residual / d z at the unknowns (-> 0 at a fold, where the
    robot snaps); nan if not computed, inf for a model without unknowns."""
    certificate_margin: float = float("nan")
    """The stability certificate's own measure (``numerics.certificate``): the smallest normalized
    determinant of its free-end checks, <= 0 if it failed; nan if not computed."""
    certificate_failure: str = ""
    """Where and why the certificate failed (arc length in mm), empty if it passed or was not run."""
    fold_load_fraction: float = float("nan")
    """Where the load path folded, as a fraction of the load (status SNAPPED, ``SolverSettings(
    after_fold="snap")``); nan otherwise."""
    load_continuation: bool | None = None
    """Whether the generated solve's answer came from its load ramp (the unloaded robot solved from
    zeros, then the load followed: the cold path, whatever the guess); None where not reported
    (warm steps, closed forms, the Lyapunov loop)."""

    def __post_init__(self):
        # converged=False vetoes a CONVERGED status (e.g. dataclasses.replace(s, converged=False));
        # any other status makes converged False
        unconverged = self.status is None or (self.status == SolveStatus.CONVERGED and not self.converged)
        if unconverged:
            finite = bool(np.isfinite(self.residual_norm))
            self.status = (SolveStatus.CONVERGED if self.converged
                           else SolveStatus.ITERATION_LIMIT if finite else SolveStatus.NON_FINITE)
        self.status = SolveStatus(int(self.status))
        self.converged = self.status is SolveStatus.CONVERGED

    @property
    def reason(self) -> str:
        """One line: why the solve ended (``status.reason``; for UNSTABLE, where the certificate failed)."""
        if self.status is SolveStatus.UNSTABLE and self.certificate_failure:
            return f"{self.status.reason}: {self.certificate_failure}"
        return self.status.reason

    @property
    def tip_tangent(self) -> np.ndarray:
        return self.tip_rotation[:, 2]

    def tip_error(self, other: "Solution") -> float:
        """J_e (paper eq. 37): tip distance to ``other`` divided by the exposed length l_1."""
        return float(np.linalg.norm(self.tip_position - other.tip_position) / self.arc_length[-1])

    def to_dict(self) -> dict:
        """JSON-friendly summary (non-finite numbers become None, so strict JSON can hold it)."""

        def clean(value):
            value = np.asarray(value, dtype=float)
            if value.ndim == 0:
                return float(value) if np.isfinite(value) else None
            return [clean(v) for v in value]

        return {
            "model": self.model,
            "tip_position": clean(self.tip_position),
            "tip_rotation": clean(self.tip_rotation),
            "converged": bool(self.converged),
            "status": self.status.name,
            "reason": self.reason,
            "stable": None if self.stable is None else bool(self.stable),
            "stability_margin": clean(self.stability_margin),
            "residual_norm": clean(self.residual_norm),
            "iterations": int(self.iterations),
            "strategy": self.strategy,
            "solve_time_s": float(self.solve_time_s),
            "unknowns": clean(self.unknowns),
        }


class _Pending:
    """Marks a state field of a ``LazySolution`` that is not unpacked yet."""

    def __repr__(self):
        return "<pending>"


PENDING = _Pending()


def _lazy_state_field(name: str) -> property:
    def read(self):
        lazy = self.__dict__.setdefault("_lazy", {})
        if name not in lazy:
            self._fill_states()
        return lazy[name]

    def write(self, value):
        if value is not PENDING:
            self.__dict__.setdefault("_lazy", {})[name] = value

    return property(read, write, doc=f"{name}, unpacked from the state matrix on first read")


class LazySolution(Solution):
    """A ``Solution`` whose ``STATE_FIELDS`` are unpacked only when one of them is first read.

    ``deferred(states, unpack, **fields)`` makes one: ``states`` is a callable returning the
    numeric state matrix, ``unpack`` the model's ``state_fields`` (matrix -> the arrays) (e.g. a copy a generated solve returned, or an evaluation of a compiled
    graph at copies of (z, q, w, p)). Everything else is a plain ``Solution``: ``isinstance``,
    ``dataclasses.fields``/``replace``, ``to_dict``, ``tip_error`` work (``repr``, ``==``,
    ``tip_error``, pickling and copying fill the arrays first). Reading from several threads at
    once is safe: the fill is idempotent.
    """

    @classmethod
    def deferred(cls, states: Callable[[], np.ndarray], unpack: Callable[[np.ndarray], dict],
                 **fields) -> "LazySolution":
        solution = cls(**fields, **{name: PENDING for name in STATE_FIELDS})
        solution.__dict__["_states"] = states
        solution.__dict__["_unpack"] = unpack
        return solution

    @classmethod
    def maker(cls, unpack: Callable[[np.ndarray], dict], **fields) -> Callable[..., "LazySolution"]:
        """``make(states, margin, values)``: a ``deferred(states, unpack, **fields, **values)``
        (and ``defer_stability_margin(margin)`` unless margin is None) for hot loops (a warm step
        per call), without the dataclass ``__init__`` and without keyword packing: a copy of a
        prototype's fields (made here by ``deferred``, so every field and default is the class's
        own), the ``values`` dict over them, and fresh ``default_factory`` fields (``extras``)."""
        base = {k: v for k, v in cls.deferred(None, unpack, **fields).__dict__.items() if k != "_lazy"}
        factories = [(f.name, f.default_factory) for f in dataclass_fields(cls) if f.default_factory is not MISSING]

        def make(states, margin, values: dict) -> "LazySolution":
            solution = cls.__new__(cls)
            state = base.copy()
            for name, factory in factories:
                state[name] = factory()
            state.update(values)
            state["_states"] = states
            if margin is not None:  # as ``defer_stability_margin(margin)``
                state["_margin"], state["_margin_value"] = margin, PENDING
            solution.__dict__ = state
            return solution

        return make

    @property
    def states_filled(self) -> bool:
        """Whether the state arrays have been unpacked."""
        return len(self.__dict__.get("_lazy", {})) == len(STATE_FIELDS)

    def _fill_states(self) -> None:
        states = self.__dict__.get("_states")
        if states is None:
            raise AttributeError("this LazySolution has no state matrix to unpack")
        lazy = self.__dict__.setdefault("_lazy", {})
        for name, value in self.__dict__["_unpack"](states()).items():
            lazy.setdefault(name, value)

    def defer_stability_margin(self, compute: Callable[[], float]) -> None:
        """Compute ``stability_margin`` with ``compute()`` when it is first read (a compiled warm
        step: its Jacobian costs more than the step)."""
        self.__dict__["_margin"], self.__dict__["_margin_value"] = compute, PENDING

    def __getstate__(self):
        # A closure over buffers does not pickle: fill the arrays (and the margin) and drop it.
        for name in STATE_FIELDS + ("stability_margin",):
            getattr(self, name)
        return {k: v for k, v in self.__dict__.items() if k not in ("_states", "_unpack", "_margin")}


def _read_margin(self):
    value = self.__dict__.get("_margin_value", float("nan"))
    if value is PENDING:
        value = self.__dict__["_margin_value"] = float(self.__dict__["_margin"]())
    return value


def _write_margin(self, value):
    self.__dict__["_margin_value"] = value


LazySolution.stability_margin = property(_read_margin, _write_margin, doc="stability_margin, computed on first read "
                                         "where a compiled warm step deferred it")


for _name in STATE_FIELDS:
    setattr(LazySolution, _name, _lazy_state_field(_name))
