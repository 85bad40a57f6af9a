"""How a library is generated and built: ``CodegenSettings`` (iteration, fallbacks, which
Functions, compiler), the environment variables that override the compiler and its flags
(``resolve_cflags``, ``find_compiler``: shared with ``functions.FunctionBuildSettings``), and the
default build folder (the user's cache folder, ``default_build_dir``).

Every field carries its rule (``ctr_casadi.description.validation.setting``), so a bad value
fails here, naming the field, before any graph is built or any compiler runs. The settings are
frozen and hashable: the whole object is the cache key of the generated Functions.
"""

from __future__ import annotations

import os
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..description.validation import count, flag, number, optional, positive, setting, text, validate_fields, words

#: Environment variable that overrides the C compiler flags (a shell-quoted string).
CFLAGS_ENV = "CTR_CASADI_CFLAGS"
#: Environment variable that overrides the C compiler (default ``gcc``, then ``cc``).
CC_ENV = "CTR_CASADI_CC"
#: Environment variable that overrides the default build folder.
BUILD_DIR_ENV = "CTR_CASADI_BUILD_DIR"
#: The XDG variable of the user's cache folder (``default_build_dir``).
XDG_CACHE_ENV = "XDG_CACHE_HOME"
DEFAULT_CFLAGS = ("-O3", "-fPIC", "-shared")


@dataclass(frozen=True)
class CodegenSettings:
    """How the generated solve iterates and how the library is compiled."""

    tolerance: float = setting(1e-9, positive())
    """Max-abs residual [1/m] below which fast_newton stops and the result counts as converged."""
    max_iter: int = setting(30, count(1))
    """Newton iterations allowed in the generated solve (fast_newton's own default is 1000)."""
    specialize: bool = setting(False, flag())
    """Embed the model robot's design vector as constants (no ``p`` input)."""
    with_jacobians: bool = setting(True, flag())
    """Also generate ``<name>_jacobians`` (tip-pose Jacobian and compliance)."""
    cflags: tuple[str, ...] | None = setting(None, optional(words()))
    """Compiler flags (a sequence of strings); None means ``$CTR_CASADI_CFLAGS`` if set, else
    ``-O3 -fPIC -shared``."""
    compiler: str | None = setting(None, optional(text()))
    """C compiler; None means ``$CTR_CASADI_CC`` if set, else gcc (or cc)."""
    load_continuation_stages: int = setting(64, count(0))
    """If the first fast_newton solve fails (or lands on the unstable branch under load), solve the
    unloaded robot and follow the load with the adaptive ramp (``codegen.ramp``: step halving on a
    failed stage, the Python continuation's acceptance rules) of at most this many stage solves
    (0: no fallback). Only failed solves pay for it; the C size does not grow with it (a loop).
    The budget is per ramp: where the coarse twin's ramp and polish do not count
    (``coarse_continuation``), the ramp on the model itself has its own."""
    continuation_steps: int = setting(4, count(1))
    """First ramp step = 1 / this (``SolverSettings.continuation_steps``)."""
    corrector_max_iter: int = setting(6, count(1))
    """A ramp stage counts only if fast_newton converges within this many iterations
    (``SolverSettings.corrector_max_iter``)."""
    min_continuation_step: float = setting(1e-3, number(0.0, 1.0, low_open=True))
    """The ramp fails (status BRANCH_CHANGED) once its step is below this fraction of the load
    (``SolverSettings.min_continuation_step``)."""
    max_corrector_ratio: float = setting(0.5, positive())
    """A ramp stage whose corrector lands farther from the tangent prediction than this times (the
    predictor step + the floor) is rejected (``SolverSettings.max_corrector_ratio``)."""
    coarse_continuation: bool = setting(True, flag())
    """Run the ramp on the model's coarse twin and polish on the model, falling back to the ramp
    on the model itself (``SolverSettings.coarse_continuation``)."""
    max_polish_distance: float = setting(0.1, positive())
    """How far the polish may move the coarse twin's root, relative to 1 + its max-abs
    (``SolverSettings.max_polish_distance``)."""
    cold_start_load_number: float = setting(1.0, number(0.0, finite=False))
    """As ``SolverSettings.cold_start_load_number``: with an all-zero guess z0 and a load number
    (``ShapeModel.load_number_function``) above this, the direct fast_newton result is not used and
    the load ramp runs instead (direct Newton from zero can converge to another, unstable branch).
    Only with ``load_continuation_stages`` > 0; ``inf`` disables it."""
    chord_iterations: int = setting(0, count(0))
    """If > 0, try a chord Newton first (the Jacobian at the guess only, then this many
    residual-only steps with it) and run fast_newton only if that misses the tolerance. Cheaper
    for warm starts (one Jacobian instead of one per iteration); the result then agrees with the
    Python solve to the tolerance, not to rounding. 0 (default): fast_newton only."""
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
    derivative_directions: int = setting(2, count(1))
    """``max_num_dir`` of the graph wrappers that get differentiated: forward derivatives are
    generated for this many directions at once and called repeatedly. Measured on the Cosserat
    graph (MX + mapaccum): 2 gives ~3x smaller C and a faster Jacobian than all directions at once."""

    def __post_init__(self):
        validate_fields(self)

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


def default_build_dir() -> Path:
    """``$CTR_CASADI_BUILD_DIR`` if set, else the user's cache folder by the XDG rule:
    ``$XDG_CACHE_HOME/ctr_casadi`` if that variable holds an absolute path (the XDG Base
    Directory spec ignores a relative one), else ``~/.cache/ctr_casadi``. One cache per user,
    whatever the working directory, so every process and checkout finds the libraries built
    before (a build is keyed by its hash: sharing it is safe)."""
    env = os.environ.get(BUILD_DIR_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get(XDG_CACHE_ENV)
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "ctr_casadi"
