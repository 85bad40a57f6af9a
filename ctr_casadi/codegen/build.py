"""Building a library: its cache key (``build_hash``), the C sources, the compiler run, and the
build folder that publishes it.

A build lives in ``<out_dir>/<name>_<hash>/`` (the C source and header, the controller header,
``lib<name>.so`` and ``build.json``). The hash covers the serialized Functions, the casadi
version, the compiler and its flags, the library name and the design vector, so a rebuild happens
only when one of those changes.

Several processes may build the same library at once (a test run and a study, two workers of a
batch). Each one writes and compiles in its own folder ``<name>_<hash>.tmp-<pid>-<random>`` next to
the final one, writes ``build.json`` last, and publishes the folder with one atomic
``os.rename``. If another process published first, its build is kept and this one deleted. A
reader trusts only a folder that has ``build.json`` and the library, so it never sees half a build.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import secrets
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

BUILD_INFO = "build.json"


class CompileError(RuntimeError):
    """The C compiler failed; the build folder with the sources is kept for inspection."""


@dataclass(frozen=True)
class Build:
    """A published build folder and its ``build.json``."""

    directory: Path
    name: str
    rebuilt: bool
    """True if this process's build was published, False if a published one was found or won."""
    info: dict

    @property
    def library(self) -> Path:
        return self.directory / f"lib{self.name}.so"

    @property
    def source(self) -> Path:
        return self.directory / f"{self.name}.c"

    @property
    def header(self) -> Path:
        return self.directory / f"{self.name}.h"

    @property
    def controller_header(self) -> Path:
        return self.directory / f"{self.name}_controller.h"


def build_hash(functions: list[ca.Function], compiler: str, cflags: tuple[str, ...], extra: str) -> str:
    """16 hex digits of the SHA-256 of the Functions, casadi version, compiler, flags and ``extra``."""
    digest = hashlib.sha256()
    for f in functions:
        try:
            digest.update(f.serialize().encode())
        except RuntimeError:
            # A Function that cannot serialize is hashed by its generated C instead.
            cg = ca.CodeGenerator("hash_probe")
            cg.add(f)
            digest.update(cg.dump().encode())
    digest.update(f"casadi={ca.__version__};cc={compiler};cflags={' '.join(cflags)};{extra}".encode())
    return digest.hexdigest()[:16]


def read_build(directory: Path, name: str) -> Build | None:
    """The published build in ``directory``, or None if it is not one (no ``build.json`` or no
    library: missing, or a build that never finished)."""
    found = Build(Path(directory), name, rebuilt=False, info={})
    info = found.directory / BUILD_INFO
    if not (info.is_file() and found.library.is_file()):
        return None
    return Build(found.directory, name, rebuilt=False, info=json.loads(info.read_text()))


def write_sources(directory: Path, name: str, functions: list[ca.Function], controller_header: str | None) -> float:
    """Generate ``<name>.c``, ``<name>.h`` and (unless ``controller_header`` is None: a library no
    controller calls) ``<name>_controller.h`` into ``directory``; returns the CasADi generation
    time [s]."""
    start = time.perf_counter()
    cg = ca.CodeGenerator(name, {"with_header": True})
    for f in functions:
        cg.add(f)
    cg.generate(str(directory) + os.sep)
    generation_time = time.perf_counter() - start
    if controller_header is not None:
        (directory / f"{name}_controller.h").write_text(controller_header)
    return generation_time


def compile_library(directory: Path, name: str, compiler: str, cflags: tuple[str, ...]) -> tuple[list[str], float]:
    """Compile ``<name>.c`` into ``lib<name>.so`` inside ``directory``; returns (command, seconds).

    The command runs in ``directory`` with relative file names, so neither it nor the library
    depends on the (temporary) folder it was built in."""
    command = [compiler, *cflags, f"{name}.c", "-o", f"lib{name}.so", "-lm"]
    start = time.perf_counter()
    done = subprocess.run(command, cwd=directory, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise CompileError(f"compiling {directory / (name + '.c')} failed ({' '.join(command)}); the sources "
                           f"are kept there:\n{done.stderr}")
    return command, seconds


def _unique_sibling(final: Path, kind: str) -> Path:
    return final.with_name(f"{final.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}")


def _rename(source: Path, target: Path) -> bool:
    """Atomic ``os.rename`` of a folder; False if ``target`` already exists (and is not empty)."""
    try:
        os.rename(source, target)
    except OSError as error:
        if error.errno in (errno.ENOTEMPTY, errno.EEXIST):
            return False
        raise
    return True


def _discard(folder: Path) -> None:
    """Move ``folder`` aside (atomically: no other process sees it half deleted), then delete it."""
    aside = _unique_sibling(folder, "stale")
    try:
        os.rename(folder, aside)
    except FileNotFoundError:
        return
    shutil.rmtree(aside, ignore_errors=True)


def publish(staging: Path, final: Path, name: str, info: dict) -> Build:
    """Rename the complete build ``staging`` (with ``build.json`` = ``info``) to ``final``; if a
    published build is already there (another process was faster), keep it and delete ``staging``.

    A ``final`` folder that is not a published build (no ``build.json``: a build that never
    finished) is moved aside and deleted, then the rename is tried once more."""
    if _rename(staging, final):
        return Build(final, name, rebuilt=True, info=info)
    theirs = read_build(final, name)
    if theirs is None:
        _discard(final)
        if _rename(staging, final):
            return Build(final, name, rebuilt=True, info=info)
        theirs = read_build(final, name)
        if theirs is None:
            raise RuntimeError(f"cannot publish the build {staging} as {final}: the folder is in the way")
    shutil.rmtree(staging, ignore_errors=True)
    return theirs


def build_library(out_dir: Path, name: str, digest: str, functions: list[ca.Function], controller_header: str | None,
                  compiler: str, cflags: tuple[str, ...], info: dict, announce=None) -> Build:
    """The published build ``out_dir/<name>_<digest>``: found, or generated, compiled and
    published (module docstring). ``info`` goes into ``build.json`` with the timings and sizes;
    ``controller_header`` None: no ``<name>_controller.h``; ``announce(folder)``, if given, is
    called before a build starts (not when one is found)."""
    final = Path(out_dir) / f"{name}_{digest}"
    found = read_build(final, name)
    if found is not None:
        return found
    if announce is not None:
        announce(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    staging = _unique_sibling(final, "tmp")
    staging.mkdir()
    try:
        generation_time = write_sources(staging, name, functions, controller_header)
        command, compile_time = compile_library(staging, name, compiler, cflags)
    except CompileError:
        raise  # keeps its sources for inspection (the error names the folder)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    build_info = {
        "compile_time_s": compile_time,
        "generation_time_s": generation_time,
        "c_size_bytes": (staging / f"{name}.c").stat().st_size,
        "command": command,
        "casadi": ca.__version__,
        **info,
    }
    (staging / BUILD_INFO).write_text(json.dumps(build_info, indent=1, default=str))
    return publish(staging, final, name, build_info)
