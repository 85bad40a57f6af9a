"""Generated C for controllers: the model's solve (and its exact tip Jacobians) as a C library.

``generate(model)`` takes the model's ONE graph (``ShapeModel.graph``) and builds from it

* ``<name>_solve(q, w, p, z0) -> (z, tip_position, tip_rotation, backbone, states,
  [model extras], residual_norm, converged, load_continuation)``: fast_newton on the graph's
  residual with a load-ramp fallback, and an honest ``converged`` flag (``solve``);
* ``<name>_solve_tip``: the same solve without the state matrix (what batches and controllers need);
* ``<name>_jacobians(q, w, p, z) -> (jacobian_actuation 6x2n, compliance 6x6)`` at a converged
  ``z`` (implicit-function derivatives, ``ctr_casadi.analysis.jacobians``);
* ``<name>_warm_step``: the controller step that carries the shooting Jacobian (``warm_step``);
* ``<name>_graph``: the model graph alone (states on demand for a warm step's result);
* ``<name>_batch_chain`` (``with_batch_chain``): the warm step chained over a block of
  configurations, what the vector batch calls (``batch_chain``).

With ``specialize=True`` the design vector ``p`` of one robot is substituted as constants before
generation, and the functions lose their ``p`` input. The C file, its header and a thin
controller header (``header``, from ``templates/``) are compiled with the system C compiler into
``lib<name>.so`` in a build folder keyed by a hash (``build``, safe for concurrent processes);
``GeneratedModel`` calls the library from Python through ctypes (``runtime``, ``ctypes_api``,
``stepper``).

``compile_functions(name, {role: Function})`` (``functions``) compiles any other named Functions
(an NLP's kernels, say) into one library through the same build cache and loads them back as
``casadi.external``; CasADi's VM where there is no compiler.

One build serves every robot of a model shape: the design vector is a run-time input and not
part of the build hash unless ``specialize`` (``plan``). Every build announces itself on one line
on stderr (``announce``). ``export(model, directory)`` (``export``) writes the C of a model as a
folder that builds on its own with CMake (sources, a controller header with the robot's design,
``CMakeLists.txt``, ``example.c``, ``README.md``; ``ctr-casadi export``).

The modules: ``settings`` (the build folder), ``plan`` (a library's Functions, name and hash),
``announce``, ``export`` and ``export_text``, ``roles`` (which Functions go into a library),
``header``, ``build``, ``functions`` (``compile_functions``), ``backend`` (the backend of
``model.solve``, ``follow_path``, ``tip_jacobians``: registered with ``models.backends`` on import;
``CTR_CASADI_BACKEND`` = auto / c / vm). The Functions it generates are the solve policy's
(``ctr_casadi.policy``: solve, ramp, warm step, batch chain, ``CodegenSettings``), which the VM
evaluates where nothing is compiled; calling a library from Python is ``ctr_casadi.runtime``
(``GeneratedModel``, ``WarmStepper``, ``CompiledFunction``). Their public names are re-exported here.
"""

from __future__ import annotations

from dataclasses import fields, replace

from ..models.base import ShapeModel
from ..policy.batch_chain import BATCH_CHAIN_OUTPUTS, batch_chain_function
from ..policy.settings import CodegenSettings
from ..policy.pieces import rootfinder
from ..policy.solve import solve_functions
from ..policy.warm_step import WARM_STEP_OUTPUTS, warm_step_function
from ..runtime.ctypes_api import CompiledFunction, Sparsity, Workspace
from ..runtime.generated_model import GeneratedModel, TipSolve
from ..runtime.stepper import WarmStep, WarmStepper
from . import backend
from .build import build_hash
from .export import Export, export, export_files
from .functions import CompiledFunctions, FunctionBuildSettings, compile_functions
from .header import controller_header
from .plan import LibraryPlan, build_plan, plan_library
from .roles import generated_function_roles, generated_functions
from .settings import default_build_dir


def _settings_with(settings: CodegenSettings | None, overrides: dict) -> CodegenSettings:
    settings = settings or CodegenSettings()
    unknown = set(overrides) - {f.name for f in fields(CodegenSettings)}
    if unknown:
        raise ValueError(f"unknown codegen settings {sorted(unknown)}")
    return replace(settings, **overrides) if overrides else settings


def generate(model: ShapeModel, out_dir=None, name: str | None = None, settings: CodegenSettings | None = None,
             announce=None, **overrides) -> GeneratedModel:
    """Generate, compile (or reuse) the C library of ``model``'s solve; returns a ``GeneratedModel``.

    ``out_dir`` defaults to ``default_build_dir()``; each build lives in ``out_dir/<name>_<hash>/``,
    one per model shape (``plan``: the design vector is a run-time input, not in the hash, unless
    ``specialize``), and the returned library runs with ``model``'s own design vector.
    ``name`` (a C identifier) prefixes every C symbol; default ``ctr_<model.name>`` (+ ``_spec``).
    Keyword ``overrides`` replace fields of ``settings`` (e.g. ``tolerance=1e-10, specialize=True``).
    Before a library is built (not when the cache has it) ``announce(folder)`` is called; None
    (default) prints one line on stderr saying what is built where and why
    (``announce.announce_build``), False prints nothing.
    """
    settings = _settings_with(settings, overrides)
    plan = plan_library(model, name, settings)
    build = build_plan(plan, out_dir, announce)
    return GeneratedModel.from_build(model, build, settings, plan.function_names)


def with_batch_chain(generated: GeneratedModel) -> GeneratedModel:
    """``generated`` if its library has the ``batch_chain`` role, else the same library generated
    with ``with_batch_chain=True`` (same folder and name; cached by hash like every build, and
    remembered on ``generated``)."""
    if "batch_chain" in generated.function_names:
        return generated
    chained = generated.__dict__.get("_with_batch_chain")
    if chained is None:
        chained = generate(generated.model, out_dir=generated.directory.parent, name=generated.name,
                           settings=replace(generated.settings, with_batch_chain=True))
        generated.__dict__["_with_batch_chain"] = chained
    return chained


#: The compiled backend of ``model.solve`` (``backend``), registered with ``models.backends``.
COMPILED_BACKEND = backend.register(generate)

__all__ = ["BATCH_CHAIN_OUTPUTS", "COMPILED_BACKEND", "CodegenSettings", "CompiledFunction", "CompiledFunctions", "Export",
           "FunctionBuildSettings", "GeneratedModel", "LibraryPlan", "Sparsity", "TipSolve", "build_plan",
           "controller_header", "export", "export_files", "plan_library",
           "WARM_STEP_OUTPUTS", "WarmStep", "WarmStepper", "Workspace", "batch_chain_function", "build_hash", "compile_functions",
           "default_build_dir", "generate", "generated_function_roles", "generated_functions", "rootfinder",
           "solve_functions", "warm_step_function", "with_batch_chain"]
