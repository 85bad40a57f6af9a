"""The compiled backend: ``model.solve``, ``model.stability`` and ``tip_jacobians`` run the
model's generated library (``generate``), not CasADi's virtual machine.

Importing ``ctr_casadi.codegen`` registers a ``CompiledBackend`` (``register``) with
``models.backends`` (the hook the models call; they never import codegen). Which backend runs is
``BackendSettings.backend``, or else ``$CTR_CASADI_BACKEND``, else "auto" -- the words of
``functions.BACKENDS``:

* "auto": compiled C when a C compiler is found (``settings.find_compiler``), else the VM with
  ONE ``RuntimeWarning`` per process (shared with ``compile_functions``);
* "c": compiled C, a ``RuntimeError`` without a compiler;
* "vm": the VM always (the Python Newton with its continuation, as before).

Per model, on its first compiled call, ``generate`` finds the library in the hash-keyed build
cache or builds it -- 10-70 s once, announced by one line on stderr saying where and why
(``announce``). The library is kept on the model (``served_library.ModelLibrary``). Then:

* ``solve`` without a guess (or with another ``robot``): ``GeneratedModel.solve`` (fast_newton,
  the load ramp for a cold start under a large load).
* ``solve`` with a guess: one ``WarmStepper`` step (``<name>_warm_step``) per thread and model.
  The stepper carries the shooting Jacobian J to the next call when that call's guess is the
  ``unknowns`` this one returned (a path, ``follow_path``); any other guess restarts it with J = 0,
  so the step takes a fresh Jacobian (the result does not depend on earlier calls). The input
  checks are the ones of ``ShapeModel.encode``, done on cached numbers (``FastInputs``).
* ``stability``: ``<name>_shooting_jacobian``; ``tip_jacobians``: ``<name>_jacobians``.
* the judgement of a cold solve and of the warm steps that do not continue a vouched-for root
  (``ModelLibrary.warm_solve`` says which): the stability certificate on the Jacobi fields of
  ``<name>_states_jacobian`` (the numpy part of ``numerics.certificate`` in Python): a root that
  fails it is UNSTABLE, as in the VM.
* a guessed solve (warm step or generated solve) whose root is UNSTABLE is solved again without
  the guess (``models.cold_resolve``: strategy "cold-resolve+fast-newton..."), except where the
  cold solve is what ran: a generated solve from an all-zero guess (the C takes it as the cold
  start: that ABI rule stays) or a warm step whose answer is its cold stage.

A compiled solve that does not converge is solved again in the VM (``rescue_in_vm``, on by
default: the VM's continuation also ramps the tube rotations), so the compiled backend converges
wherever the VM did. Models without unknowns (PCC) and the paper's Lyapunov loop always run in
the VM. ``use_library(model, generated)`` serves a model from a library the caller built
(``generate`` with its own settings); ``using("vm")`` switches backend for a ``with`` block.
"""

from __future__ import annotations

import os
import threading
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..description.validation import flag, one_of, optional, setting, validate_fields
from ..models import backends
from ..models.base import ShapeModel
from ..models.cold_resolve import cold_resolved
from ..numerics.stability import det_sign, stability_margin
from ..numerics.status import SolveStatus
from .announce import announce_build
from .functions import BACKENDS, FunctionBuildSettings, _folder, _vm_fallback
from .runtime import GeneratedModel
from .served_library import ModelLibrary
from .settings import CodegenSettings, find_compiler

#: Environment variable that chooses the backend when ``BackendSettings.backend`` is None.
BACKEND_ENV = "CTR_CASADI_BACKEND"


@dataclass(frozen=True)
class BackendSettings:
    """Which backend ``model.solve`` uses and how the compiled one builds (module docstring)."""

    backend: str | None = setting(None, optional(one_of(*BACKENDS)))
    """"auto", "c" or "vm"; None: ``$CTR_CASADI_BACKEND`` if set, else "auto"."""
    build_dir: str | None = setting(None, optional(_folder))
    """Folder of the model libraries; None: ``default_build_dir()`` ($CTR_CASADI_BUILD_DIR, else
    the user's cache folder ~/.cache/ctr_casadi)."""
    announce: bool = setting(True, flag())
    """Print one line on stderr when a model's library is built (not found in the cache)."""
    rescue_in_vm: bool = setting(True, flag())
    """Solve again in the VM when a compiled solve does not converge (module docstring)."""

    def __post_init__(self):
        validate_fields(self)

    def resolved_backend(self) -> str:
        """``backend``, else ``$CTR_CASADI_BACKEND`` (checked), else "auto"."""
        if self.backend is not None:
            return self.backend
        value = os.environ.get(BACKEND_ENV) or "auto"
        return value if value in BACKENDS else one_of(*BACKENDS)(f"${BACKEND_ENV}", value)


#: The process's settings and the backend they resolve to ($CTR_CASADI_BACKEND is read when the
#: settings are set: on first use, and by every ``configure``).
_current: list = []


def backend_settings() -> BackendSettings:
    """The process's backend settings."""
    if not _current:
        configure()
    return _current[0]


def resolved_backend() -> str:
    """The backend that runs now: "auto", "c" or "vm" (``BackendSettings.resolved_backend``)."""
    if not _current:
        configure()
    return _current[1]


def effective_backend() -> str:
    """What a model with unknowns runs now: "c" (compiled) or "vm" ("auto" resolved by whether
    this machine has a C compiler)."""
    backend = resolved_backend()
    return "c" if backend == "c" or (backend == "auto" and find_compiler() is not None) else "vm"


def configure(settings: BackendSettings | None = None, **changes) -> BackendSettings:
    """Set the process's backend settings (``settings``, then field ``changes``); returns the
    previous ones. ``configure()`` restores the defaults."""
    settings = settings or BackendSettings()
    if not isinstance(settings, BackendSettings):
        raise ValueError(f"settings must be a BackendSettings, got {type(settings).__name__}")
    settings = replace(settings, **changes)
    previous = _current[0] if _current else BackendSettings()
    _current[:] = [settings, settings.resolved_backend()]
    return previous


@contextmanager
def using(backend: str):
    """``with using("vm"): ...``: the process's backend for the block (not per thread)."""
    previous = configure(backend_settings(), backend=backend)
    try:
        yield
    finally:
        configure(previous)


def codegen_settings(model: ShapeModel) -> CodegenSettings:
    """The library settings that solve like ``model.settings``: its tolerance, iteration cap,
    cold-start rule and load-ramp step control (initial steps, corrector iterations, smallest
    step, the budget of stage solves, the coarse twin and its polish), the ramp only if the model
    continues."""
    solver = model.settings
    return CodegenSettings(tolerance=solver.tolerance, max_iter=solver.max_iter,
                           cold_start_load_number=solver.cold_start_load_number,
                           continuation_steps=solver.continuation_steps, corrector_max_iter=solver.corrector_max_iter,
                           min_continuation_step=solver.min_continuation_step,
                           max_corrector_ratio=solver.max_corrector_ratio,
                           coarse_continuation=solver.coarse_continuation,
                           max_polish_distance=solver.max_polish_distance,
                           load_continuation_stages=solver.max_continuation_solves if solver.continuation else 0)


def use_library(model: ShapeModel, generated: GeneratedModel | None) -> None:
    """Serve ``model`` from ``generated`` (a library of this model; None: forget it, and build
    the default one on the next compiled call)."""
    if generated is not None and generated.model is not model:
        raise ValueError("generated must be a library of this model (generate(model, ...))")
    model.__dict__.pop("_compiled_backend", None)
    if generated is not None:
        model.__dict__["_compiled_backend"] = ModelLibrary(model, generated)


def announce(model: ShapeModel, folder) -> None:
    """The one line printed before a model's library is built (``announce.announce_build``: the
    model, its tubes, the folder, the reason; on stderr, above any progress bar)."""
    folder = Path(folder)
    name = folder.name.rsplit("_", 1)[0]
    announce_build(model, folder, name, f"first compiled use of the model; 10-70 s, once; {BACKEND_ENV}=vm skips it")


def check_inputs(model: ShapeModel, actuation, loads, guess, robot) -> None:
    """``ShapeModel.encode``'s and the guess's ValueError (naming the field and the rule) for
    inputs no library is needed to reject: raised before the first compiled call builds one."""
    model.encode(actuation, loads, robot)
    if guess is not None:
        model._check_guess(guess)


class CompiledBackend:
    """The backend ``models.backends`` calls (``register``)."""

    def __init__(self, generate):
        self.generate = generate
        """``codegen.generate`` (passed in: it lives in the package, which imports this module)."""
        self._lock = threading.Lock()

    def library(self, model: ShapeModel) -> ModelLibrary | None:
        """The model's library (found or built on first use), or None where the VM runs."""
        backend = _current[1] if _current else resolved_backend()
        if backend == "vm":
            return None
        served = model.__dict__.get("_compiled_backend")
        if served is not None:
            return served
        if not (isinstance(model, ShapeModel) and model.n_unknowns):
            return None
        if find_compiler() is None:
            _vm_fallback(FunctionBuildSettings(backend=backend), f"the {model.name} model")
            return None
        with self._lock:
            served = model.__dict__.get("_compiled_backend")
            if served is None:
                settings = backend_settings()
                hook = (lambda folder: announce(model, folder)) if settings.announce else False
                generated = self.generate(model, out_dir=settings.build_dir, settings=codegen_settings(model),
                                          announce=hook)
                served = model.__dict__["_compiled_backend"] = ModelLibrary(model, generated)
        return served

    def solve(self, model, actuation, loads, guess, robot):
        if model.__dict__.get("_compiled_backend") is None and resolved_backend() != "vm":
            check_inputs(model, actuation, loads, guess, robot)  # before a library is built for them
        library = self.library(model)
        if library is None:
            return None
        warm = guess is not None and robot is None and library.warm
        solution = self._solve_judged(model, library, actuation, loads, guess, robot, warm)
        # A guess never buys an unstable root (models.cold_resolve): solved again on the cold path,
        # unless that is what ran (the generated solve takes an all-zero guess as a cold start).
        if solution is not None and solution.status is SolveStatus.UNSTABLE and guess is not None and not (
                library.local.cold_ran if warm else not np.any(np.asarray(guess, dtype=float))):
            cold = self._solve_judged(model, library, actuation, loads, None, robot, False)
            solution = solution if cold is None else cold_resolved(solution, cold)
        if solution is None or not solution.converged and backend_settings().rescue_in_vm:
            return None  # ShapeModel.solve goes on in the VM
        return solution

    def _solve_judged(self, model, library, actuation, loads, guess, robot, warm: bool):
        """One warm step (``warm``) or generated solve, judged (``_judge``), or None."""
        if warm:
            solution = library.warm_solve(actuation, loads, guess)  # a converged one judged by the step
            if solution.status is SolveStatus.UNSTABLE:
                self._judge(model, solution, robot)
            return solution
        solution = library.solve(actuation, loads, guess, robot)
        if solution is not None:
            self._judge(model, solution, robot)
        return solution

    def _judge(self, model, solution, robot) -> None:
        """``stable``, ``stability_margin`` and the certificate fields of a compiled root, as the
        VM solve gives them: the exact shooting Jacobian at it (``<name>_shooting_jacobian``: the
        margin, the det sign) and the stability certificate on the Jacobi fields computed in C
        (``<name>_states_jacobian``, ``ModelLibrary.certificate``); ``stable`` is det sign ==
        the reference's and certified. A CONVERGED root that is not stable becomes UNSTABLE (its
        ``reason`` names where the certificate failed); an UNSTABLE one keeps its status."""
        if solution.status not in (SolveStatus.CONVERGED, SolveStatus.UNSTABLE) or not solution.unknowns.size:
            return
        point = self._point(model, solution, robot)
        if point is None:
            return
        library, z, q, w, p = point
        jacobian = np.array(library.generated.evaluate("shooting_jacobian", z=z, q=q, w=w, p=p).out("jacobian"))
        solution.stability_margin, sign = stability_margin(jacobian), det_sign(jacobian)
        solution.stable = bool(sign == model.reference_det_sign)
        checked = library.certificate(z, q, w, p)
        if checked is not None:
            solution.certificate_margin, solution.certificate_failure = checked.margin, checked.failure
            solution.stable = solution.stable and not checked.refuted
        if solution.status is SolveStatus.CONVERGED and not solution.stable:
            solution.status, solution.converged, solution.strategy = SolveStatus.UNSTABLE, False, "failed"

    def _point(self, model, solution, robot):
        """(library, z, q, w, p) of a solution for the library's functions, or None (the VM runs;
        a specialized library cannot take another robot)."""
        library = self.library(model)
        if library is None:
            return None
        generated = library.generated
        if robot is None:
            (q, w), p = library.inputs.encode(solution.actuation, solution.loads), generated.design_vector
        elif generated.specialized:
            return None
        else:
            q, w, p = model.encode(solution.actuation, solution.loads, robot)
        return library, np.asarray(solution.unknowns, dtype=float).ravel(), q, w, p

    def shooting_jacobian(self, model, solution, robot):
        point = self._point(model, solution, robot)
        if point is None:
            return None
        library, z, q, w, p = point
        workspace = library.generated.evaluate("shooting_jacobian", z=z, q=q, w=w, p=p)
        return np.array(workspace.out("jacobian"))

    def tip_jacobians(self, model, solution, robot):
        library = self.library(model)
        if library is None or not library.generated.settings.with_jacobians or (
                robot is not None and library.generated.specialized):
            return None
        return library.generated.tip_jacobians(solution, robot)


def compiled_library(model: ShapeModel) -> GeneratedModel | None:
    """The library the compiled backend serves ``model`` from (found or built on first use, as
    for ``model.solve``), or None where the VM runs (backend "vm", no compiler, no unknowns)."""
    backend = backends.registered()
    library = backend.library(model) if isinstance(backend, CompiledBackend) else None
    return None if library is None else library.generated


def register(generate) -> CompiledBackend:
    """Register the compiled backend, building with ``generate`` (``codegen.generate``), with
    ``models.backends``; ``codegen/__init__`` calls it on import. Returns it."""
    backend = CompiledBackend(generate)
    backends.register(backend)
    return backend
