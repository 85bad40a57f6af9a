"""Generated C for controllers: the model's solve (and its exact tip Jacobians) as a C library.

Everything that generates or compiles C lives in this module. ``generate(model)`` takes the
model's ONE graph (``ShapeModel.graph``) and builds from it

* ``<name>_solve(q, w, p, z0) -> (z, tip_position, tip_rotation, backbone, states,
  [model extras], residual_norm, converged)``: CasADi's ``fast_newton`` rootfinder (the only
  rootfinder of casadi 3.8 that can be code-generated) on the graph's residual, followed by
  an evaluation of the graph at the result. ``fast_newton`` does not report failure, so the
  function computes the max-abs residual at its own result and a ``converged`` flag (1.0 iff the
  residual is <= the tolerance and the unknowns and residual are finite).
  If that first solve fails, or the guess is all zeros and the load number exceeds
  ``cold_start_load_number`` (the Python solve's cold-start policy: direct Newton from zero can
  land on another, unstable branch), a short-circuiting fallback solves again from the guess with
  the forces ramped in over ``load_continuation_stages`` fast_newton solves (unloaded first); the
  ``load_continuation`` output says it was used. Its result counts as converged only if every
  stage converged and the sign of det(d residual / d z) at the final root equals the one at the
  unloaded root (no jump to another branch). Cold PCS solves of 20 random Table 2 configurations
  under the Table 3 loads: 6 / 12 / 19 of 20 converge with 8 / 16 / 32 stages, every one on the
  Python solve's root (default 32; the Python solve, with adaptive steps, converges in 20).
* ``<name>_solve_tip``: the same solve without the state matrix (what batches and controllers need).
* ``<name>_jacobians(q, w, p, z) -> (jacobian_actuation 6x2n, compliance 6x6)`` at a converged
  ``z`` (implicit-function derivatives, see ``jacobians.py``).

With ``specialize=True`` the design vector ``p`` of one robot is substituted as constants before
generation, and the functions lose their ``p`` input.

The C file, its header and a thin controller header (``<name>_controller.h``: sizes, load-vector
offsets, the robot's design vector, and a small workspace API) are written to a build folder and
compiled with the system C compiler into ``lib<name>.so``. The folder name carries a hash of the
serialized Functions, the casadi version, the compiler and its flags, so a rebuild happens only
when one of those changes.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..description.loads import Loads
from ..description.robot import Actuation, Robot
from ..models.base import ShapeModel
from ..models.solution import Solution
from .header import controller_header as render_controller_header
from .roles import generated_function_roles, generated_functions
from .settings import CodegenSettings, default_build_dir
from .solve import rootfinder, solve_functions
from .warm_step import WARM_STEP_OUTPUTS, warm_step_function

# --- the library ----------------------------------------------------------------------------
@dataclass
class GeneratedModel:
    """A compiled library of a model's solve; call it through ``casadi.external``."""

    model: ShapeModel
    name: str
    directory: Path
    library: Path
    source: Path
    header: Path
    controller_header: Path
    settings: CodegenSettings
    rebuilt: bool
    """True if this call generated and compiled the library, False if a cached build was reused."""
    compile_time_s: float
    """Compiler wall time of the (cached or fresh) build [s]."""
    generation_time_s: float
    """CasADi C generation wall time [s]."""
    c_size_bytes: int
    function_names: dict = field(default_factory=dict)
    """Role ("solve", "solve_tip", "jacobians") -> C symbol."""

    def __post_init__(self):
        self._externals = {}

    def function(self, role: str) -> ca.Function:
        """The external Function of ``role`` ("solve", "solve_tip" or "jacobians")."""
        if role not in self.function_names:
            raise ValueError(f"role must be one of {sorted(self.function_names)}, got {role!r}")
        if role not in self._externals:
            self._externals[role] = ca.external(self.function_names[role], str(self.library))
        return self._externals[role]

    @property
    def specialized(self) -> bool:
        return self.settings.specialize

    def _inputs(self, actuation: Actuation, loads: Loads | None, guess, robot: Robot | None):
        if self.specialized and robot is not None:
            raise ValueError("robot cannot be changed: this library embeds its robot's design parameters")
        q, w, p = self.model.encode(actuation, loads, robot)
        z0 = self.model.default_guess(q, w, p) if guess is None else self.model._check_guess(guess)
        args = [q, w, z0] if self.specialized else [q, w, p, z0]
        return q, w, p, args

    def solve(self, actuation: Actuation, loads: Loads | None = None, guess=None, robot: Robot | None = None) -> Solution:
        """Solve in generated C; returns the same ``Solution`` as ``model.solve``.

        ``iterations`` is -1: fast_newton does not report its iteration count. No continuation
        is attempted: a failed solve comes back with ``converged=False`` and strategy "failed".
        """
        q, w, p, args = self._inputs(actuation, loads, guess, robot)
        f = self.function("solve")
        start = time.perf_counter()
        out = f.call(args)
        elapsed = time.perf_counter() - start
        named = dict(zip(f.name_out(), out))
        converged = bool(float(named["converged"]) > 0.5)
        strategy = "fast-newton+load-continuation" if float(named["load_continuation"]) > 0.5 else "fast-newton"
        return self.model.solution_from_outputs(
            named, named["z"], skip=("z", "backbone", "residual_norm", "converged", "load_continuation"),
            converged=converged, residual_norm=float(named["residual_norm"]), iterations=-1,
            strategy=strategy if converged else "failed", solve_time_s=elapsed, actuation=actuation, loads=loads,
        )

    def tip_jacobians(self, solution: Solution, robot: Robot | None = None):
        """(jacobian_actuation 6x2n, compliance 6x6) from the generated C; fills ``solution``."""
        if not self.settings.with_jacobians:
            raise ValueError("this library was generated with with_jacobians=False")
        if not solution.converged:
            raise ValueError("solution must be converged: implicit-function derivatives need a root")
        q, w, p, args = self._inputs(solution.actuation, solution.loads, solution.unknowns, robot)
        jac, comp = (np.asarray(v) for v in self.function("jacobians").call(args))
        solution.jacobian_actuation, solution.compliance = jac, comp
        return jac, comp


def _build_hash(functions: list[ca.Function], compiler: str, cflags: tuple[str, ...], extra: str) -> str:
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


def generate(model: ShapeModel, out_dir=None, name: str | None = None, settings: CodegenSettings | None = None,
             **overrides) -> GeneratedModel:
    """Generate, compile (or reuse) the C library of ``model``'s solve; returns a ``GeneratedModel``.

    ``out_dir`` defaults to ``default_build_dir()``; each build lives in ``out_dir/<name>_<hash>/``.
    ``name`` (a C identifier) prefixes every C symbol; default ``ctr_<model.name>`` (+ ``_spec``).
    Keyword ``overrides`` replace fields of ``settings`` (e.g. ``tolerance=1e-10, specialize=True``).
    """
    if not isinstance(model, ShapeModel):
        raise ValueError(f"model must be a ctr_casadi ShapeModel, got {type(model).__name__}")
    settings = settings or CodegenSettings()
    if overrides:
        unknown = set(overrides) - set(CodegenSettings.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown codegen settings {sorted(unknown)}")
        settings = CodegenSettings(**{**settings.__dict__, **overrides})
    if name is None:
        name = "ctr_" + model.name + ("_spec" if settings.specialize else "")
    if not (name.isidentifier() and name.isascii()):
        raise ValueError(f"name must be a C identifier (letters, digits, _), got {name!r}")
    compiler, cflags = settings.resolved_compiler(), settings.resolved_cflags()

    by_role = generated_function_roles(model, settings)
    roles = list(by_role)
    c_names = {role: f"{name}_{role}" for role in roles}
    functions = []
    for role, f in by_role.items():
        k_in, k_out = f.n_in(), f.n_out()
        args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(k_in)]
        out = f.call(args)
        functions.append(ca.Function(c_names[role], args, out, f.name_in(), f.name_out()))
    function_names = {role: c_names[role] for role in roles}

    design_tag = ",".join(f"{v:.17g}" for v in model.robot.design_vector())
    digest = _build_hash(functions, compiler, cflags, f"name={name};design={design_tag}")
    directory = Path(out_dir) if out_dir is not None else default_build_dir()
    directory = directory / f"{name}_{digest}"
    source, header = directory / f"{name}.c", directory / f"{name}.h"
    controller_header = directory / f"{name}_controller.h"
    library, meta_path = directory / f"lib{name}.so", directory / "build.json"

    if library.exists() and meta_path.exists():
        meta = json.loads(meta_path.read_text())
        return GeneratedModel(model, name, directory, library, source, header, controller_header, settings,
                              rebuilt=False, compile_time_s=meta["compile_time_s"],
                              generation_time_s=meta["generation_time_s"], c_size_bytes=meta["c_size_bytes"],
                              function_names=function_names)

    directory.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    cg = ca.CodeGenerator(name, {"with_header": True})
    for f in functions:
        cg.add(f)
    cg.generate(str(directory) + os.sep)
    generation_time = time.perf_counter() - start
    controller_header.write_text(render_controller_header(model, name, {r: c_names[r] for r in roles if r != "solve"}, settings))

    # Compile to a temporary name and rename, so a concurrent reader never sees half a library.
    partial = directory / f"lib{name}.so.partial"
    command = [compiler, *cflags, str(source), "-o", str(partial), "-lm"]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    compile_time = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"compiling {source} failed ({' '.join(command)}):\n{done.stderr}")
    os.replace(partial, library)
    meta = {
        "compile_time_s": compile_time,
        "generation_time_s": generation_time,
        "c_size_bytes": source.stat().st_size,
        "command": command,
        "casadi": ca.__version__,
        "settings": {k: v for k, v in settings.__dict__.items()},
        "functions": function_names,
    }
    meta_path.write_text(json.dumps(meta, indent=1, default=str))
    return GeneratedModel(model, name, directory, library, source, header, controller_header, settings,
                          rebuilt=True, compile_time_s=compile_time, generation_time_s=generation_time,
                          c_size_bytes=meta["c_size_bytes"], function_names=function_names)
