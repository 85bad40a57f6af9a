"""The one line on stderr that says a library is about to be built: what (the model, its number
of tubes), where (the build folder) and why (no build with this hash, an unfinished build in
the way), before the 10-70 s of generation and compilation start.

``generate`` prints it for every build it starts (not when the cache has the library), the
compiled backend with its own context (``backend.announce``), and ``compile_functions`` with the
roles of its Functions (``announce_functions``). It goes through ``tqdm.write``:
a progress bar drawn on stderr (a path, a study) is cleared, the line printed whole with its
newline, and the bar redrawn below it, so the line never shares a terminal line with a bar.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from tqdm import tqdm

from ..models.base import ShapeModel
from .build import read_build


def other_builds(folder: Path, name: str) -> list[str]:
    """The published builds of library ``name`` beside ``folder`` (other hashes)."""
    parent = Path(folder).parent
    if not parent.is_dir():
        return []
    pattern = re.compile(re.escape(name) + r"_[0-9a-f]{16}")
    return sorted(p.name for p in parent.iterdir() if p != Path(folder) and pattern.fullmatch(p.name)
                  and read_build(p, name) is not None)


def build_reason(folder: Path, name: str) -> str:
    """Why ``folder`` (not a published build) has to be built."""
    folder = Path(folder)
    if folder.exists():
        return "the folder holds an unfinished build (no build.json or no library)"
    others = other_builds(folder, name)
    if others:
        return (f"no build with this hash ({len(others)} other build(s) of {name} there differ in the model "
                "shape or settings, casadi or the compiler)")
    return "no build with this hash in the cache"


def build_line(model: ShapeModel, folder: Path, name: str, context: str) -> str:
    """The line: ``ctr_casadi: building the C library of this <model> model in <folder>: <n>
    tubes, <reason> (<context>)``."""
    return (f"ctr_casadi: building the C library of this {model.name} model in {folder}: {model.n_tubes} tubes, "
            f"{build_reason(folder, name)} ({context})")


def say(line: str) -> None:
    """Print ``line`` on stderr on a line of its own, above any tqdm bar (module docstring)."""
    tqdm.write(line, file=sys.stderr)
    sys.stderr.flush()


def announce_build(model: ShapeModel, folder: Path, name: str, context: str = "generate; 10-70 s, once") -> None:
    """Print ``build_line`` (``say``)."""
    say(build_line(model, folder, name, context))


def announce_functions(folder: Path, name: str, roles) -> None:
    """The line of a ``compile_functions`` build (Functions of no model: their roles instead)."""
    say(f"ctr_casadi: building the C library {name} ({', '.join(roles)}) in {folder}: "
        f"{build_reason(folder, name)} (compile_functions; once)")
