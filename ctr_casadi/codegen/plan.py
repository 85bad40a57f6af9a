"""What one library of a model is before anything is written: its name, its Functions named for
C, the compiler and flags, and the hash that keys its build folder (``LibraryPlan``). ``generate``
builds from a plan; ``export`` finds the plan's cached sources or writes them.

**One build per model shape.** The design vector ``p`` is a run-time input of every generated
function (unless ``specialize``), so it is not part of the hash: two robots with the same number
of tubes, the same model and the same settings (different diameters, lengths, curvatures) share
one build, and each ``GeneratedModel`` passes its own model's design at run time. The model
graph does not depend on the design structurally (zero-length segments are skipped by a switch
inside the graph, ``models.empty_segments``), so the serialized Functions are the same; if they
ever differed, the hash would too. A specialized library embeds its robot's design as constants:
its hash covers the design vector.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..models.base import ShapeModel
from .announce import announce_build
from .build import Build, build_hash, build_library
from .header import controller_header
from .roles import PYTHON_ONLY_ROLES, generated_function_roles, named_for_c
from ..policy.settings import DEFAULT_CFLAGS, CodegenSettings, find_compiler, resolve_cflags
from .settings import default_build_dir


@dataclass(frozen=True)
class LibraryPlan:
    """A library of ``model`` named ``name`` under ``settings`` (module docstring)."""

    model: ShapeModel
    name: str
    settings: CodegenSettings
    functions: dict
    """Role -> the CasADi Function of that role, named ``<name>_<role>`` (its C symbol)."""
    compiler: str | None
    """The resolved C compiler; None if there is none (then ``digest`` is None too)."""
    cflags: tuple[str, ...]
    digest: str | None
    """16 hex digits that key the build folder ``<name>_<digest>`` (``build.build_hash``)."""

    @property
    def function_names(self) -> dict[str, str]:
        """Role -> C symbol."""
        return {role: f.name() for role, f in self.functions.items()}

    @property
    def controller_functions(self) -> dict[str, str]:
        """Role -> C symbol of the functions the cached controller header gives workspaces."""
        return {role: symbol for role, symbol in self.function_names.items() if role not in PYTHON_ONLY_ROLES}

    def folder(self, out_dir) -> Path:
        """The build folder in ``out_dir``."""
        if self.digest is None:
            raise RuntimeError("no C compiler found (tried gcc, cc): a library without one has no build folder")
        return Path(out_dir) / f"{self.name}_{self.digest}"


def default_name(model: ShapeModel, settings: CodegenSettings) -> str:
    """``ctr_<model.name>`` (+ ``_spec`` when specialized)."""
    return "ctr_" + model.name + ("_spec" if settings.specialize else "")


def check_name(name: str) -> str:
    """``name`` if it is a C identifier, else a ValueError naming the rule."""
    if not (isinstance(name, str) and name.isidentifier() and name.isascii()):
        raise ValueError(f"name must be a C identifier (ASCII letters, digits, _; not starting with a digit), "
                         f"got {name!r}")
    return name


def hash_extra(model: ShapeModel, name: str, settings: CodegenSettings) -> str:
    """What the hash covers besides the Functions, casadi and the compiler: the library name, and
    the design vector only when it is embedded (module docstring)."""
    if not settings.specialize:
        return f"name={name}"
    return f"name={name};design=" + ",".join(f"{v:.17g}" for v in model.robot.design_vector())


def plan_library(model: ShapeModel, name: str | None, settings: CodegenSettings) -> LibraryPlan:
    """The plan of ``model``'s library (``name`` None: ``default_name``). Without a C compiler
    the plan has no compiler and no digest (sources can still be written)."""
    if not isinstance(model, ShapeModel):
        raise ValueError(f"model must be a ctr_casadi ShapeModel, got {type(model).__name__}")
    name = check_name(default_name(model, settings) if name is None else name)
    compiler = find_compiler(settings.compiler)
    cflags = resolve_cflags(settings.cflags, DEFAULT_CFLAGS)
    functions = named_for_c(generated_function_roles(model, settings), name)
    digest = None if compiler is None else build_hash(list(functions.values()), compiler, cflags,
                                                     hash_extra(model, name, settings))
    return LibraryPlan(model, name, settings, functions, compiler, cflags, digest)



def build_plan(plan: LibraryPlan, out_dir=None, announce=None) -> Build:
    """The published build of ``plan`` in ``out_dir`` (default ``default_build_dir()``): found,
    or generated, compiled and published (``build.build_library``) with the cached controller
    header. ``announce(folder)`` before a build starts; None: ``announce.announce_build``'s line
    on stderr; False: nothing. A RuntimeError without a C compiler."""
    settings = plan.settings
    compiler = settings.resolved_compiler()  # the RuntimeError without a compiler
    header = controller_header(plan.model, plan.name, plan.controller_functions, settings)
    info = {"settings": dict(settings.__dict__), "functions": plan.function_names}
    if announce is None:
        def announce(folder):
            announce_build(plan.model, folder, plan.name)
    return build_library(default_build_dir() if out_dir is None else out_dir, plan.name, plan.digest,
                         list(plan.functions.values()), header, compiler, plan.cflags, info, announce or None)
