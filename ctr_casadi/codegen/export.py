"""``export(model, directory)``: the generated C of a model as a folder a C project builds on
its own, with stable file names (``export_files``):

* ``<name>.c``, ``<name>.h``: the generated functions (``generate``'s, named ``<name>_<role>``),
  copied from the published build in the cache when there is one for this shape (the C is the
  same for every design of a shape, ``plan``), else generated (a few seconds, no compiler run);
* ``<name>_controller.h``: the controller header (``header``) with the exported robot's design
  vector ``<name>_design`` and the full solve with the backbone states, ``<name>_solve_shape``
  (``templates/solve.h``);
* ``CMakeLists.txt`` (a STATIC library ``<name>`` and the ``example``), ``example.c`` (one solve
  at the export's actuation and loads, printing the tip) and ``README.md``, from
  ``templates/export/``.

Only ``compile=True`` builds ``lib<name>.so`` (in the build cache, announced, then copied).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..description.loads import Loads
from ..description.robot import Actuation, Robot
from ..models.base import ShapeModel
from .backend import codegen_settings
from .build import read_build, write_sources
from .export_text import example_fields, readme_fields
from .header import controller_header, template
from .plan import LibraryPlan, build_plan, plan_library
from ..policy.settings import CodegenSettings
from .settings import default_build_dir


@dataclass(frozen=True)
class Export:
    """What ``export`` wrote."""

    directory: Path
    name: str
    files: tuple[Path, ...]
    """Every file written, in ``export_files`` order (+ ``lib<name>.so`` with ``compile``)."""
    sources_from: Path | None
    """The cached build folder the C sources were copied from; None: generated for the export."""
    library: Path | None
    """``lib<name>.so`` (``compile=True``), else None."""


def export_files(name: str) -> tuple[str, ...]:
    """The file names of an export of library ``name`` (without the optional ``lib<name>.so``)."""
    return (f"{name}.c", f"{name}.h", f"{name}_controller.h", "CMakeLists.txt", "example.c", "README.md")


def default_actuation(robot: Robot) -> Actuation:
    """alpha = 0; beta_i = (L_i - L_n) / 2: the outermost tube fully out, every inner tube half of
    its extra length beyond it (valid for every robot that has a valid actuation: L_i >= L_i+1)."""
    lengths = np.array([t.straight_length + t.curved_length for t in robot.tubes])
    return Actuation(alpha=(0.0,) * robot.n_tubes, beta=tuple(0.5 * (lengths - lengths[-1])))


def _directory(directory) -> Path:
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ValueError(f"directory must be a folder, got the file {str(directory)!r}")
    directory.mkdir(parents=True, exist_ok=True)
    return directory


def _sources(plan: LibraryPlan, directory: Path, compile: bool, build_dir) -> tuple[Path | None, Path | None]:
    """Write ``<name>.c`` and ``<name>.h`` (and ``lib<name>.so`` with ``compile``) into
    ``directory``; returns (the cached build folder they came from or None, the library or None)."""
    cache = default_build_dir() if build_dir is None else Path(build_dir)
    name, stale = plan.name, directory / f"lib{plan.name}.so"
    build = build_plan(plan, cache) if compile else (
        read_build(plan.folder(cache), name) if plan.digest is not None else None)
    if build is None:
        write_sources(directory, name, list(plan.functions.values()), None)
        stale.unlink(missing_ok=True)  # an earlier compiled export's library would not match
        return None, None
    for source in (build.source, build.header) + ((build.library,) if compile else ()):
        shutil.copyfile(source, directory / source.name)
    if not compile:
        stale.unlink(missing_ok=True)
    return build.directory, (directory / build.library.name) if compile else None


def export(model: ShapeModel, directory, name: str = "ctr_robot", compile: bool = False, *,
           settings: CodegenSettings | None = None, actuation: Actuation | None = None,
           loads: Loads | None = None, build_dir=None) -> Export:
    """Write the export of ``model`` into ``directory`` (module docstring; created if missing,
    the export's files overwritten); returns the ``Export``.

    ``name``: the library, a C identifier prefixing every symbol. ``compile``: also build
    ``lib<name>.so`` (through the build cache ``build_dir``, default ``default_build_dir()``).
    ``settings``: the ``CodegenSettings`` (default: those that solve like ``model.settings``,
    ``backend.codegen_settings``). ``actuation`` and ``loads``: what ``example.c`` solves (default
    ``default_actuation``, no load); checked by ``model.encode`` first.
    """
    if not isinstance(compile, bool):
        raise ValueError(f"compile must be True or False, got {compile!r}")
    if not isinstance(model, ShapeModel):
        raise ValueError(f"model must be a ctr_casadi ShapeModel, got {type(model).__name__}")
    settings = codegen_settings(model) if settings is None else settings
    if not isinstance(settings, CodegenSettings):
        raise ValueError(f"settings must be a CodegenSettings, got {type(settings).__name__}")
    actuation = default_actuation(model.robot) if actuation is None else actuation
    q, w, _ = model.encode(actuation, loads)  # the ValueError naming the field, before any work
    plan = plan_library(model, name, settings)
    directory = _directory(directory)
    sources_from, library = _sources(plan, directory, compile, build_dir)
    roles = {role: symbol for role, symbol in plan.function_names.items() if role != "batch_chain"}
    texts = {
        f"{plan.name}_controller.h": controller_header(model, plan.name, roles, settings, embed_design=True),
        "CMakeLists.txt": template("export/CMakeLists.txt").substitute(readme_fields(plan)),
        "example.c": template("export/example.c").substitute(example_fields(plan, loads, q, w)),
        "README.md": template("export/README.md").substitute(readme_fields(plan)),
    }
    for file, text in texts.items():
        (directory / file).write_text(text)
    files = tuple(directory / f for f in export_files(plan.name)) + ((library,) if library else ())
    return Export(directory, plan.name, files, sources_from, library)
