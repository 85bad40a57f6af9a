"""Many configurations at once: the model's fast_newton solve mapped over threads.

``solve_batch`` evaluates ``Function.map(N, "thread", threads)`` of the solve Function that
``codegen`` generates (``<model>_solve_tip``): the compiled library's when a ``GeneratedModel`` is
passed, else the same Function evaluated by CasADi's virtual machine. Like the generated solve,
it does no continuation: each configuration reports its own ``converged`` flag.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from ..codegen import CodegenSettings, GeneratedModel, solve_functions
from ..description.loads import Loads
from ..models.base import ShapeModel
from ..description.robot import Actuation


@dataclass
class BatchResult:
    """Results of a batch, one row per configuration (numpy arrays, SI, base frame)."""

    unknowns: np.ndarray
    """(N, n_z) unknowns (usable as guesses)."""
    tip_position: np.ndarray
    """(N, 3) tip positions [m]."""
    tip_rotation: np.ndarray
    """(N, 3, 3) tip rotations."""
    residual_norm: np.ndarray
    """(N,) max-abs residual at the result [1/m]."""
    converged: np.ndarray
    """(N,) bool: residual <= tolerance and finite."""
    solve_time_s: float
    """Wall time of the mapped call [s]."""


_MAP_CACHE_ATTRIBUTE = "_batch_map_cache"


def _mapped(owner, function: ca.Function, size: int, threads: int) -> ca.Function:
    cache = owner.__dict__.setdefault(_MAP_CACHE_ATTRIBUTE, {})
    key = (function.name(), size, threads)
    if key not in cache:
        cache[key] = function.map(size, "thread", threads)
    return cache[key]


def solve_batch(model, actuations: Sequence[Actuation], loads=None, guesses=None, threads: int = 2,
                settings: CodegenSettings | None = None) -> BatchResult:
    """Solve every actuation in ``actuations`` (with ``loads``: one ``Loads`` for all, or one per
    actuation) in parallel threads.

    ``model`` is a ``ShapeModel`` (CasADi virtual machine) or a ``GeneratedModel`` (compiled C).
    ``guesses``: None (each model's default guess), one guess for all, or an (N, n_z) array.
    ``settings`` (tolerance, max_iter) apply to a ``ShapeModel`` only; a ``GeneratedModel``
    uses the settings it was generated with.
    """
    if isinstance(model, GeneratedModel):
        generated, shape_model = model, model.model
        function = generated.function("solve_tip")
        specialized = generated.specialized
        owner = generated
    elif isinstance(model, ShapeModel):
        shape_model = model
        settings = settings or CodegenSettings()
        function = solve_functions(model, settings)["solve_tip"]
        specialized = settings.specialize
        owner = model
    else:
        raise ValueError(f"model must be a ShapeModel or GeneratedModel, got {type(model).__name__}")
    if int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    actuations = list(actuations)
    size = len(actuations)
    if size == 0:
        raise ValueError("actuations must contain at least one Actuation")
    if loads is None or isinstance(loads, Loads):
        load_list = [loads] * size
    else:
        load_list = list(loads)
        if len(load_list) != size:
            raise ValueError(f"loads must be one Loads or {size} of them (one per actuation), got {len(load_list)}")
    n_z = shape_model.n_unknowns
    columns_q, columns_w, columns_p, columns_z = [], [], [], []
    for k, (actuation, load) in enumerate(zip(actuations, load_list)):
        try:
            q, w, p = shape_model.encode(actuation, load)
        except ValueError as error:
            raise ValueError(f"actuations[{k}] / loads[{k}]: {error}") from None
        columns_q.append(q)
        columns_w.append(w)
        columns_p.append(p)
        if guesses is None:
            columns_z.append(shape_model.default_guess(q, w, p))
    if guesses is not None:
        guesses = np.asarray(guesses, dtype=float)
        if guesses.ndim == 1:
            guesses = np.tile(guesses, (size, 1))
        if guesses.shape != (size, n_z):
            raise ValueError(f"guesses must have shape ({size}, {n_z}) or ({n_z},), got {guesses.shape}")
        if not np.all(np.isfinite(guesses)):
            raise ValueError("guesses must be finite")
        columns_z = list(guesses)
    args = [np.column_stack(columns_q), np.column_stack(columns_w)]
    if not specialized:
        args.append(np.column_stack(columns_p))
    args.append(np.column_stack(columns_z).reshape(n_z, size))
    mapped = _mapped(owner, function, size, int(threads))
    start = time.perf_counter()
    z, position, rotation, norm, converged = mapped.call(args)
    elapsed = time.perf_counter() - start
    rotation = np.asarray(rotation).reshape(3, size, 3)  # 3 x (3 N): one 3-column block per configuration
    return BatchResult(
        unknowns=np.asarray(z).T.copy(),
        tip_position=np.asarray(position).T.copy(),
        tip_rotation=np.ascontiguousarray(rotation.transpose(1, 0, 2)),
        residual_norm=np.asarray(norm).ravel(),
        converged=np.asarray(converged).ravel() > 0.5,
        solve_time_s=elapsed,
    )
