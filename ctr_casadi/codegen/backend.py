"""The compiled backend: ``model.solve``, ``model.stability`` and ``tip_jacobians`` run the
model's generated library (``generate``), not CasADi's virtual machine.

Importing ``ctr_casadi.codegen`` registers a ``CompiledBackend`` (``register``) with
``models.backends`` (the hook the models call; they never import codegen). Which backend runs is
``BackendSettings.backend``, or else ``$CTR_CASADI_BACKEND``, else "auto" -- the words of
``functions.BACKENDS``:

* "auto": compiled C when a C compiler is found (``settings.find_compiler``), else the VM with
  ONE ``RuntimeWarning`` per process (shared with ``compile_functions``);
* "c": compiled C, a ``RuntimeError`` without a compiler;
* "vm": the VM always: the same solve Function evaluated by CasADi's virtual machine
  (``vm_library.VMLibrary``), so both backends follow one policy.

Per model, on its first compiled call, ``generate`` finds the library in the hash-keyed build
cache or builds it -- 10-70 s once, announced by one line on stderr saying where and why
(``announce``). The library is kept on the model (``served_library.ModelLibrary``). Then:

* ``solve`` without a guess (or with another ``robot``): ``GeneratedModel.solve`` (the generated
  solve with cold_start = 1: fast_newton, the load ramp for a cold start under a large load).
* ``solve`` with a guess: one ``WarmStepper`` step (``<name>_warm_step``) per thread and model.
  The stepper carries the shooting Jacobian J to the next call when that call's guess is the
  ``unknowns`` this one returned (a path, ``follow_path``); any other guess restarts it with J = 0,
  so the step takes a fresh Jacobian (the result does not depend on earlier calls). The input
  checks are the ones of ``ShapeModel.encode``, done on cached numbers (``FastInputs``).
* ``stability``: ``<name>_shooting_jacobian``; ``tip_jacobians``: ``<name>_jacobians``.
* the judgement of every root the library does not vouch for (a cold or guessed solve, the warm
  steps that do not continue a vouched-for root: ``ModelLibrary.warm_solve`` says which), on
  both backends (``_judge``): the shooting Jacobian's det sign and smallest singular value, and
  the stability certificate on the Jacobi fields (``<name>_states_jacobian`` in C, the graph in
  the VM; the numpy part of ``numerics.certificate``): a root that fails it is UNSTABLE.
* a guessed solve whose root is UNSTABLE and was bought by the guess (the direct solve from it,
  or a warm step's chord or full-solve stage) is solved again without the guess
  (``models.cold_resolve``: strategy "cold-resolve+fast-newton..."); a root the cold path itself
  gave (the load ramp, which starts from the unloaded robot solved from zeros, or a warm step's
  cold stage 3) is not solved a second time.

A compiled solve that does not converge is reported as it is: the VM would follow the same
policy to the same answer. Models without unknowns (PCC) and the paper's Lyapunov loop run their
own closed form and loop. ``use_library(model, generated)`` serves a model from a library the
caller built (``generate`` with its own settings); ``using("vm")`` switches backend for a
``with`` block.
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
from ..runtime.generated_model import GeneratedModel
from ..runtime.served_library import STRATEGIES, ModelLibrary
from ..policy.settings import CodegenSettings, find_compiler
from ..policy.vm_library import VMLibrary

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
    """The library settings that solve like ``model.settings``: its policy fields
    (``SolverSettings``, which ``CodegenSettings`` extends), the rest at their defaults."""
    return CodegenSettings(**vars(model.settings.solver_settings()))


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

    def library(self, model: ShapeModel) -> ModelLibrary | VMLibrary | None:
        """The model's compiled library (found or built on first use), its ``VMLibrary`` where the
        VM runs, or None for a model without unknowns (its own closed form)."""
        if not (isinstance(model, ShapeModel) and model.n_unknowns):
            return None
        backend = _current[1] if _current else resolved_backend()
        served = model.__dict__.get("_compiled_backend")
        if backend == "vm" or (served is None and find_compiler() is None):
            if backend != "vm":
                _vm_fallback(FunctionBuildSettings(backend=backend), f"the {model.name} model")
            return vm_library(model)
        if served is not None:
            return served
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
        if robot is not None and isinstance(library, ModelLibrary) and library.generated.specialized:
            library = vm_library(model)  # a library that embeds its robot cannot take another: the VM can
        warm = guess is not None and robot is None and library.warm
        solution = self._solve_judged(model, library, actuation, loads, guess, robot, warm)
        # A guess never buys an unstable root (models.cold_resolve): solved again on the cold path,
        # unless that is what ran (the load ramp from the unloaded robot, a warm step's cold stage).
        if solution is not None and solution.status is SolveStatus.UNSTABLE and guess is not None and not (
                library.local.cold_ran if warm else solution.load_continuation):
            cold = self._solve_judged(model, library, actuation, loads, None, robot, False)
            solution = solution if cold is None else cold_resolved(solution, cold)
        return solution

    def _solve_judged(self, model, library, actuation, loads, guess, robot, warm: bool):
        """One warm step (``warm``) or generated solve, judged (``_judge``), or None."""
        if warm:
            solution = library.warm_solve(actuation, loads, guess)  # a converged one judged by the step
            if solution.status is SolveStatus.UNSTABLE:
                self._judge(model, library, solution, robot)
                if solution.converged:  # the exact test found the carried matrix's verdict wrong
                    solution.strategy = STRATEGIES[library.local.stage]
            return solution
        solution = library.solve(actuation, loads, guess, robot)
        if solution is not None:
            self._judge(model, library, solution, robot)
        return solution

    def _judge(self, model, library, solution, robot) -> None:
        """``stable``, ``stability_margin`` and the certificate fields of a root the library
        returned (``library.judge_point``: the exact shooting Jacobian at it, for the margin and
        the det sign, and the stability certificate on its Jacobi fields); ``stable`` is det sign
        == the reference's and certified. The status follows the verdict: a CONVERGED root that is
        not stable becomes UNSTABLE (its ``reason`` names where the certificate failed), an
        UNSTABLE one (a warm step's carried matrix) that the exact test finds stable CONVERGED."""
        if solution.status not in (SolveStatus.CONVERGED, SolveStatus.UNSTABLE, SolveStatus.SNAPPED) or \
                not solution.unknowns.size:
            return
        point = library.point(solution, robot)
        if point is None:
            return
        jacobian, checked = library.judge_point(*point)
        solution.stability_margin, sign = stability_margin(jacobian), det_sign(jacobian)
        solution.stable = bool(sign == model.reference_det_sign)
        if checked is not None:
            solution.certificate_margin, solution.certificate_failure = checked.margin, checked.failure
            solution.stable = solution.stable and not checked.refuted
        if solution.status in (SolveStatus.CONVERGED, SolveStatus.SNAPPED) and not solution.stable:
            solution.status, solution.converged, solution.strategy = SolveStatus.UNSTABLE, False, "failed"
        elif solution.status is SolveStatus.UNSTABLE and solution.stable and solution.residual_norm <= \
                library.settings.tolerance:
            solution.status, solution.converged = SolveStatus.CONVERGED, True

    def _compiled(self, model, solution, robot):
        """(library, z, q, w, p) for a compiled library's own functions, or None (the VM runs; a
        specialized library cannot take another robot)."""
        library = self.library(model)
        if not isinstance(library, ModelLibrary):
            return None
        point = library.point(solution, robot)
        return None if point is None else (library, *point)

    def shooting_jacobian(self, model, solution, robot):
        compiled = self._compiled(model, solution, robot)
        if compiled is None:
            return None
        library, z, q, w, p = compiled
        workspace = library.generated.evaluate("shooting_jacobian", z=z, q=q, w=w, p=p)
        return np.array(workspace.out("jacobian"))

    def tip_jacobians(self, model, solution, robot):
        library = self.library(model)
        if not isinstance(library, ModelLibrary) or not library.generated.settings.with_jacobians or (
                robot is not None and library.generated.specialized):
            return None
        return library.generated.tip_jacobians(solution, robot)


#: Held while a model's ``VMLibrary`` is made: threads sharing a model share one (and its lock).
_VM_LIBRARY_LOCK = threading.Lock()


def vm_library(model: ShapeModel) -> VMLibrary:
    """The model's ``VMLibrary`` under its settings as they are now (``codegen_settings``; a
    new one when they changed)."""
    settings = codegen_settings(model)
    served = model.__dict__.get("_vm_library")
    if served is None or served.settings != settings:
        with _VM_LIBRARY_LOCK:
            served = model.__dict__.get("_vm_library")
            if served is None or served.settings != settings:
                served = model.__dict__["_vm_library"] = VMLibrary(model, settings)
    return served


def solve_without_cold_resolve(model: ShapeModel, actuation, loads=None, guess=None, robot=None):
    """What ``model.solve`` returns before a guessed UNSTABLE root is solved again cold
    (``models.cold_resolve``): the one judged solve (a warm step or the generated solve) of the
    backend that runs now, e.g. to see the root a guess alone buys."""
    served = backends.registered()
    library = served.library(model) if isinstance(served, CompiledBackend) else None
    if library is None:
        raise ValueError(f"the {model.name} model has no solve policy to run (no unknowns)")
    warm = guess is not None and robot is None and library.warm
    return served._solve_judged(model, library, actuation, loads, guess, robot, warm)


def compiled_library(model: ShapeModel) -> GeneratedModel | None:
    """The library the compiled backend serves ``model`` from (found or built on first use, as
    for ``model.solve``), or None where the VM runs (backend "vm", no compiler, no unknowns)."""
    backend = backends.registered()
    library = backend.library(model) if isinstance(backend, CompiledBackend) else None
    return library.generated if isinstance(library, ModelLibrary) else None


def register(generate) -> CompiledBackend:
    """Register the compiled backend, building with ``generate`` (``codegen.generate``), with
    ``models.backends``; ``codegen/__init__`` calls it on import. Returns it."""
    backend = CompiledBackend(generate)
    backends.register(backend)
    return backend
