"""Any named CasADi Functions compiled once into one cached library and loaded back as
``casadi.external`` -- or run in CasADi's virtual machine where no C compiler exists.

``compile_functions(name, {role: Function}, settings)`` is for the Functions that are not a
model's solve: an NLP's per-target kernels, a study's derivative functions, anything a caller
evaluates many times from Python. It names each Function ``<name>_<role>`` (``roles.named_for_c``,
as ``generate`` does), hashes them with ``build.build_hash`` (serialized Functions, casadi
version, compiler, flags) and builds them with ``build.build_library``, so it has the same cache
and the same concurrency safety as the model libraries: a per-process staging folder, published
by one atomic rename; a second caller -- this process, a process pool, a Dask worker sharing the
build folder -- loads the published library and compiles nothing. No file lock is needed.

Why a module of its own rather than more of ``build.py``: ``build.py`` is the build folder (hash,
sources, compiler run, publish) and knows nothing about who calls it; ``generate`` (``__init__``)
and this module are its two callers. What this one adds is caller-side: the backend choice
(compiled C, or the VM with one warning per process when there is no compiler), the optimization
flag as a setting (``-O1`` by default: large derivative kernels compile in about a third of the
``-O2``/``-O3`` time and run as fast, measured on the design study's kernels), and the loading.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ..description.validation import one_of, optional, setting, text, validate_fields, words
from .announce import announce_functions
from .build import Build, build_hash, build_library
from .roles import named_for_c
from ..policy.settings import CC_ENV, find_compiler, resolve_cflags
from .settings import default_build_dir

BACKENDS = ("auto", "c", "vm")
#: The flags every library of this module gets after the optimization flag.
SHARED_LIBRARY_FLAGS = ("-fPIC", "-shared")
_warned_no_compiler = False


def _optimization_flag(name: str, value) -> str:
    if not (isinstance(value, str) and value.startswith("-O")):
        raise ValueError(f"{name} must be a compiler optimization flag such as '-O1', got {value!r}")
    return value


def _folder(name: str, value) -> str:
    if not isinstance(value, (str, Path)) or not str(value):
        raise ValueError(f"{name} must be a folder path, got {value!r}")
    return str(value)


@dataclass(frozen=True)
class FunctionBuildSettings:
    """How (and whether) ``compile_functions`` compiles."""

    backend: str = setting("auto", one_of(*BACKENDS))
    """"auto": compiled C when a C compiler is found, else CasADi's virtual machine (one warning
    per process); "c": compiled C, an error without a compiler; "vm": never compile."""
    optimization: str = setting("-O1", _optimization_flag)
    """The compiler's optimization flag (used unless ``cflags`` or ``$CTR_CASADI_CFLAGS`` give
    all the flags). -O1: measured on the design kernels (0.6 MB of C), a third of the -O2/-O3
    compile time at the same speed; -O0 compiles 3x faster but runs the Hessian 2.5x slower."""
    cflags: tuple[str, ...] | None = setting(None, optional(words()))
    """All compiler flags; None: ``$CTR_CASADI_CFLAGS`` if set, else ``(optimization, -fPIC,
    -shared)``."""
    compiler: str | None = setting(None, optional(text()))
    """C compiler; None: ``$CTR_CASADI_CC`` if set, else gcc, else cc (else: no compiler)."""
    build_dir: str | None = setting(None, optional(_folder))
    """Folder of the builds; None: ``default_build_dir()`` ($CTR_CASADI_BUILD_DIR, else the
    user's cache folder ~/.cache/ctr_casadi)."""

    def __post_init__(self):
        validate_fields(self)

    def resolved_cflags(self) -> tuple[str, ...]:
        """The flags the compiler gets (``cflags`` field docstring)."""
        return resolve_cflags(self.cflags, (self.optimization, *SHARED_LIBRARY_FLAGS))

    def resolved_compiler(self) -> str | None:
        """The compiler command, or None if this machine has none."""
        return find_compiler(self.compiler)

    def directory(self) -> Path:
        return Path(self.build_dir) if self.build_dir is not None else default_build_dir()


@dataclass(frozen=True)
class CompiledFunctions:
    """The Functions of one ``compile_functions`` call."""

    functions: dict
    """Role -> Function: a ``casadi.external`` of the library, or (VM) the Function given."""
    backend: str
    """"c" (compiled) or "vm"."""
    build: Build | None = None
    """The published build (None in the VM)."""

    @property
    def rebuilt(self) -> bool:
        """True if this call generated, compiled and published the library."""
        return self.build is not None and self.build.rebuilt

    def summary(self) -> dict:
        """Plain numbers for a study's summary: backend, library, whether it was built now, and
        the build's own record (generation and compile time, C size, command)."""
        if self.build is None:
            return {"backend": self.backend, "rebuilt": False, "library": ""}
        info = self.build.info
        return {"backend": self.backend, "rebuilt": self.build.rebuilt, "library": str(self.build.library),
                "generation_time_s": info.get("generation_time_s"), "compile_time_s": info.get("compile_time_s"),
                "c_size_bytes": info.get("c_size_bytes"), "command": " ".join(info.get("command", []))}


def _vm_fallback(settings: FunctionBuildSettings, name: str) -> None:
    """Raise for backend "c"; otherwise warn once per process that the VM runs instead."""
    global _warned_no_compiler
    if settings.backend == "c":
        raise RuntimeError(f"no C compiler found for {name} (tried ${CC_ENV}, gcc, cc)")
    if not _warned_no_compiler:
        warnings.warn(f"no C compiler found: {name} and every later library run in CasADi's virtual machine "
                      f"(much slower; set ${CC_ENV} to a compiler)", RuntimeWarning, stacklevel=3)
        _warned_no_compiler = True


def compile_functions(name: str, functions: dict, settings: FunctionBuildSettings | None = None) -> CompiledFunctions:
    """``{role: Function}`` compiled into ``lib<name>.so`` (found in the cache, or generated,
    compiled and published; module docstring) and loaded back, keyed by role; C symbols
    ``<name>_<role>``. In the VM (backend "vm", or "auto" without a compiler) the Functions are
    returned as they are."""
    settings = settings or FunctionBuildSettings()
    if not isinstance(settings, FunctionBuildSettings):
        raise ValueError(f"settings must be a FunctionBuildSettings, got {type(settings).__name__}")
    for label in (name, *functions):
        if not (isinstance(label, str) and label.isidentifier() and label.isascii()):
            raise ValueError(f"library and role names must be C identifiers, got {label!r}")
    compiler = None if settings.backend == "vm" else settings.resolved_compiler()
    if compiler is None:
        if settings.backend != "vm":
            _vm_fallback(settings, name)
        return CompiledFunctions(dict(functions), "vm")
    named = named_for_c(functions, name)
    cflags = settings.resolved_cflags()
    digest = build_hash(list(named.values()), compiler, cflags, f"name={name}")
    info = {"functions": {role: f.name() for role, f in named.items()}}
    build = build_library(settings.directory(), name, digest, list(named.values()), None, compiler, cflags, info,
                          lambda folder: announce_functions(folder, name, list(named)))
    externals = {role: ca.external(f.name(), str(build.library)) for role, f in named.items()}
    return CompiledFunctions(externals, "c", build)
