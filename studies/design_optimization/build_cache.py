"""A build cache for compiled CasADi Functions: generate C once, compile once, load many times.

``compiled(name, functions, settings)`` writes the Functions as one C file, compiles it into a
shared library and returns ``casadi.external`` Functions of it, under
``<build dir>/<name>_<hash>/`` where the hash covers the serialized Functions, the casadi version,
the compiler and its flags (the same idea as ``ctr_casadi.codegen``'s build hash). A second call
with the same Functions -- in this process, in a process pool or on a Dask worker that shares the
build folder -- loads the library without generating or compiling anything. Concurrent builders
of the same library wait for one another (a file lock) and the library appears atomically
(compiled to a temporary name, then renamed).

Without a C compiler (or with ``backend="vm"``) the Functions themselves are returned and run in
CasADi's virtual machine; "auto" says so with one warning per process.

This module is study-local on purpose (the package is being restructured): it is the piece that
``ctr_casadi.codegen`` should absorb (see the study README, "What the package should absorb").
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from ctr_casadi.codegen.settings import CC_ENV, CFLAGS_ENV, default_build_dir

BACKENDS = ("auto", "c", "vm")
#: Flags that every build gets (a shared library); ``BuildSettings.optimization`` comes first.
_SHARED_FLAGS = ("-fPIC", "-shared")
_warned_no_compiler = False


@dataclass(frozen=True)
class BuildSettings:
    """How (and whether) the Functions are compiled."""

    backend: str = "auto"
    """"auto": compiled C when a C compiler is found, else CasADi's virtual machine (one warning);
    "c": compiled C, an error without a compiler; "vm": never compile."""
    optimization: str = "-O1"
    """The compiler's optimization flag. Measured on the design kernels (0.56 MB of C, 5 pieces
    per section; study README): -O1 compiles in about a third of the -O2/-O3 time and runs
    them as fast; -O0 compiles 3x faster than -O1 but runs the Hessian 2.5x slower."""
    extra_flags: tuple[str, ...] = ()
    """More compiler flags (after ``optimization``); ``$CTR_CASADI_CFLAGS`` adds its own."""
    compiler: str | None = None
    """C compiler; None: ``$CTR_CASADI_CC`` if set, else gcc, else cc."""
    build_dir: str | None = None
    """Folder of the builds; None: ``$CTR_CASADI_BUILD_DIR`` if set, else ./ctr_casadi_build."""

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if not (isinstance(self.optimization, str) and self.optimization.startswith("-O")):
            raise ValueError(f"optimization must be a compiler flag like -O1, got {self.optimization!r}")
        if isinstance(self.extra_flags, str) or not all(isinstance(f, str) for f in self.extra_flags):
            raise ValueError(f"extra_flags must be a tuple of strings, got {self.extra_flags!r}")
        if self.compiler is not None and not (isinstance(self.compiler, str) and self.compiler):
            raise ValueError(f"compiler must be None or a command name, got {self.compiler!r}")
        if self.build_dir is not None and not isinstance(self.build_dir, (str, os.PathLike)):
            raise ValueError(f"build_dir must be None or a path, got {self.build_dir!r}")

    def flags(self) -> tuple[str, ...]:
        env = tuple(shlex.split(os.environ.get(CFLAGS_ENV, "")))
        return (self.optimization, *self.extra_flags, *env, *_SHARED_FLAGS)

    def find_compiler(self) -> str | None:
        """The compiler command, or None if there is none on this machine."""
        for candidate in (self.compiler, os.environ.get(CC_ENV), "gcc", "cc"):
            if candidate and shutil.which(candidate):
                return candidate
        return None

    def directory(self) -> Path:
        return Path(self.build_dir) if self.build_dir is not None else default_build_dir()


@dataclass
class Build:
    """The Functions of one build, compiled (``backend == "c"``) or not (``"vm"``)."""

    functions: dict[str, ca.Function]
    """Name -> Function (a ``casadi.external`` of the library, or the original Function)."""
    backend: str
    """"c" or "vm"."""
    rebuilt: bool = False
    """True if this call generated and compiled the library."""
    library: Path | None = None
    digest: str = ""
    generation_time_s: float = 0.0
    compile_time_s: float = 0.0
    """Compiler wall time of this build (also reported for a cached build, from its build.json)."""
    c_size_bytes: int = 0
    command: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        return {"backend": self.backend, "rebuilt": self.rebuilt, "library": str(self.library or ""),
                "digest": self.digest, "generation_time_s": self.generation_time_s,
                "compile_time_s": self.compile_time_s, "c_size_bytes": self.c_size_bytes,
                "command": " ".join(self.command)}


def build_hash(functions: list[ca.Function], compiler: str, flags: tuple[str, ...], extra: str = "") -> str:
    """sha256 of the serialized Functions, the casadi version, the compiler and its flags."""
    digest = hashlib.sha256()
    for f in functions:
        digest.update(f.name().encode())
        digest.update(f.serialize().encode())
    digest.update(f"casadi={ca.__version__};cc={compiler};flags={' '.join(flags)};{extra}".encode())
    return digest.hexdigest()[:16]


def _vm(functions: dict[str, ca.Function]) -> Build:
    return Build(functions=dict(functions), backend="vm")


def compiled(name: str, functions: dict[str, ca.Function], settings: BuildSettings | None = None) -> Build:
    """The Functions ``{c_name: Function}`` of library ``name``, compiled (or loaded from the cache).

    Every Function is renamed to its key (a C identifier, unique in the library)."""
    settings = settings or BuildSettings()
    if not (name.isidentifier() and name.isascii()):
        raise ValueError(f"name must be a C identifier, got {name!r}")
    for key in functions:
        if not (key.isidentifier() and key.isascii()):
            raise ValueError(f"function names must be C identifiers, got {key!r}")
    if settings.backend == "vm":
        return _vm(functions)
    compiler = settings.find_compiler()
    if compiler is None:
        if settings.backend == "c":
            raise RuntimeError(f"no C compiler found (tried {settings.compiler or ''} ${CC_ENV}, gcc, cc)")
        global _warned_no_compiler
        if not _warned_no_compiler:
            warnings.warn("no C compiler found: the design NLP runs in CasADi's virtual machine "
                          f"(much slower; set ${CC_ENV} to a compiler)", RuntimeWarning, stacklevel=2)
            _warned_no_compiler = True
        return _vm(functions)
    renamed = {}
    for key, f in functions.items():
        if f.name() == key:
            renamed[key] = f
            continue
        args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
        renamed[key] = ca.Function(key, args, f.call(args), f.name_in(), f.name_out())
    flags = settings.flags()
    digest = build_hash(list(renamed.values()), compiler, flags, f"name={name}")
    directory = settings.directory() / f"{name}_{digest}"
    library, meta_path, source = directory / f"lib{name}.so", directory / "build.json", directory / f"{name}.c"
    directory.mkdir(parents=True, exist_ok=True)
    rebuilt = False
    with open(directory / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another process building the same library: wait for it
        if not (library.exists() and meta_path.exists()):
            start = time.perf_counter()
            generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            for f in renamed.values():
                generator.add(f)
            generator.generate(str(directory) + os.sep)
            generation_time = time.perf_counter() - start
            partial = directory / f"lib{name}.so.partial"
            command = [compiler, *flags, str(source), "-o", str(partial), "-lm"]
            start = time.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True)
            compile_time = time.perf_counter() - start
            if done.returncode != 0:
                raise RuntimeError(f"compiling {source} failed ({' '.join(command)}):\n{done.stderr[-4000:]}")
            os.replace(partial, library)
            meta_path.write_text(json.dumps({
                "generation_time_s": generation_time, "compile_time_s": compile_time,
                "c_size_bytes": source.stat().st_size, "command": command, "casadi": ca.__version__,
                "functions": sorted(renamed),
            }, indent=1))
            rebuilt = True
    meta = json.loads(meta_path.read_text())
    externals = {key: ca.external(key, str(library)) for key in renamed}
    return Build(functions=externals, backend="c", rebuilt=rebuilt, library=library, digest=digest,
                 generation_time_s=meta["generation_time_s"], compile_time_s=meta["compile_time_s"],
                 c_size_bytes=meta["c_size_bytes"], command=meta["command"])
