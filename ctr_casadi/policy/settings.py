"""The settings of the policy's generated Functions: ``CodegenSettings`` (the solve policy,
inherited from ``SolverSettings``; which Functions; the warm step's and the batch chain's
iteration; the compiler), and the environment variables that override the compiler and its flags
(``resolve_cflags``, ``find_compiler``: shared with ``codegen.functions.FunctionBuildSettings``).
The build folder is ``codegen.settings.default_build_dir``.

Every field carries its rule (``ctr_casadi.description.validation.setting``), so a bad value
fails here, naming the field, before any graph is built or any compiler runs. The settings are
frozen and hashable: the whole object is the cache key of the generated Functions.
"""

from __future__ import annotations

import os
import shlex
import shutil
from dataclasses import dataclass

from ..description.validation import count, flag, optional, setting, text, words
from ..numerics.settings import SolverSettings

#: Environment variable that overrides the C compiler flags (a shell-quoted string).
CFLAGS_ENV = "CTR_CASADI_CFLAGS"
#: Environment variable that overrides the C compiler (default ``gcc``, then ``cc``).
CC_ENV = "CTR_CASADI_CC"
DEFAULT_CFLAGS = ("-O3", "-fPIC", "-shared")


@dataclass(frozen=True)
class CodegenSettings(SolverSettings):
    """The solve policy (every field of ``SolverSettings``, inherited: ``model.solve`` runs the
    same Functions in the VM) and what to generate and how to compile it."""

    specialize: bool = setting(False, flag())
    """Embed the model robot's design vector as constants (no ``p`` input)."""
    with_jacobians: bool = setting(True, flag())
    """Also generate ``<name>_jacobians`` (tip-pose Jacobian and compliance)."""
    cflags: tuple[str, ...] | None = setting(None, optional(words()))
    """Compiler flags (a sequence of strings); None means ``$CTR_CASADI_CFLAGS`` if set, else
    ``-O3 -fPIC -shared``."""
    compiler: str | None = setting(None, optional(text()))
    """C compiler; None means ``$CTR_CASADI_CC`` if set, else gcc (or cc)."""
    tip_jacobian_directions: int = setting(2, count(1))
    """``derivative_directions`` of the generated tip Jacobians (``<name>_jacobians``), which
    differentiate in 2n + 6 + n_z directions: all at once makes the largest part of the C file."""
    warm_chord_iterations: int = setting(6, count(0))
    """Chord steps per stage of ``<name>_warm_step`` (the controller step that carries the
    shooting Jacobian, see ``warm_step_function``)."""
    warm_broyden: bool = setting(True, flag())
    """In ``<name>_warm_step``, improve the chord matrix by Broyden's ("good", inverse form)
    secant update after every chord step, and carry the updated matrix to the next call."""
    warm_step_full_solve: bool = setting(True, flag())
    """In ``<name>_warm_step``, fall back to the full generated solve (stage 2: fast_newton, then
    the load continuation, as ``<name>_solve_tip``) when both chord stages miss the tolerance,
    and to the cold solve from z = 0 (stage 3) when that fails too. False bounds the step (no
    stage 2 or 3): it returns stage 1's last chord iterate with its honest status
    (ITERATION_LIMIT, or NON_FINITE) and costs at most 2 (``warm_chord_iterations`` + 1) residual
    evaluations and 1 Jacobian evaluation (``warm_step.warm_step_bound``; the controller header's
    ``<NAME>_WARM_STEP_MAX_RESIDUALS`` and ``_MAX_JACOBIANS``); the controller decides what to do
    with a miss (e.g. run ``<name>_solve_tip`` outside its loop)."""
    with_warm_step: bool = setting(True, flag())
    """Also generate ``<name>_warm_step``."""
    with_batch_chain: bool = setting(False, flag())
    """Also generate ``<name>_batch_chain`` (``batch_chain.batch_chain_function``: the warm step
    chained over ``batch_block`` configurations, what ``solve_batch`` calls). Off by default: it
    adds about 40 % to the C of a library, and ``solve_batch`` builds the library with it on first
    use (cached by hash like every build)."""
    batch_chord_iterations: int = setting(12, count(0))
    """Chord steps per stage of the warm step inside ``<name>_batch_chain``. Neighbours in a
    batch are far farther apart than controller steps: with 6 steps 90 % of the configurations of
    a 10^6 workspace left stage 0, with 12 less than 1 % did."""
    batch_block: int = setting(256, count(1))
    """Configurations per call of ``<name>_batch_chain`` (its inputs are 2n x ``batch_block`` and
    n_w x ``batch_block``). The mapped warm step keeps every carried Jacobian, n_z^2 doubles per
    configuration of the block, in its work memory; 256 keeps it under 1 MB."""

    def resolved_cflags(self) -> tuple[str, ...]:
        """``cflags``, else ``$CTR_CASADI_CFLAGS`` (shell-split), else ``DEFAULT_CFLAGS``."""
        return resolve_cflags(self.cflags, DEFAULT_CFLAGS)

    def resolved_compiler(self) -> str:
        """``compiler``, else ``$CTR_CASADI_CC``, else the first of gcc and cc on the PATH."""
        compiler = find_compiler(self.compiler)
        if compiler is None:
            raise RuntimeError(f"no C compiler found (tried gcc, cc); set ${CC_ENV}")
        return compiler


def resolve_cflags(cflags: tuple[str, ...] | None, default: tuple[str, ...]) -> tuple[str, ...]:
    """``cflags`` if given, else ``$CTR_CASADI_CFLAGS`` (shell-split) if set, else ``default``."""
    if cflags is not None:
        return tuple(cflags)
    env = os.environ.get(CFLAGS_ENV)
    return tuple(shlex.split(env)) if env else tuple(default)


def find_compiler(preferred: str | None = None) -> str | None:
    """``preferred`` if given, else ``$CTR_CASADI_CC`` if set (both taken as they are: a wrong name
    fails when it compiles), else the first of gcc and cc on the PATH; None if there is none."""
    if preferred:
        return preferred
    env = os.environ.get(CC_ENV)
    if env:
        return env
    for candidate in ("gcc", "cc"):
        if shutil.which(candidate):
            return candidate
    return None
