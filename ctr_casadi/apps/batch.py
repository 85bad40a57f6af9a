"""Many configurations at once: ``solve_batch`` on numpy arrays.

Actuations come as a (K, 2n) array [alpha | beta] (a list of ``Actuation`` is still accepted),
loads as one ``Loads``, one load vector, a (K, load size) array or one ``Loads`` per
configuration; they are checked vectorized, by the rules of ``Actuation.validate_for`` and
``Loads.validate_for``, and a bad row is named in the ``ValueError``. Then:

* a ``GeneratedModel`` without ``guesses``: the configurations in neighbour order through the
  generated chain of warm steps, one chunk per thread (``vector_batch.chain_solve``), the misses
  re-solved cold; a library generated without ``with_batch_chain`` is generated once more with
  it (cached by hash);
* a ``GeneratedModel`` with ``guesses``: each configuration by ``<name>_solve_tip`` from its own
  guess (the same iterates as one-by-one ``GeneratedModel.solve`` calls), in threads;
* a ``ShapeModel`` without ``settings``: where the compiled backend runs (``codegen.backend``,
  as for ``model.solve``), the model's library, as a ``GeneratedModel`` above;
* a ``ShapeModel`` with ``settings``, or in the VM: CasADi's virtual machine maps the solve
  Function (``Function.map``, threads), each configuration from its guess (default: the model's
  default guess).

Every row reports its own ``status`` (``SolveStatus``) and ``converged`` flag (status CONVERGED:
max|residual| <= tolerance at the returned z, finite, det sign of the stable branch); nothing is
hidden.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..codegen import CodegenSettings, GeneratedModel, solve_functions
from ..codegen.backend import codegen_settings, compiled_library
from ..policy.solve import solve_settings
from ..description.loads import Loads
from ..description.robot import Actuation, validate_actuations
from ..models.base import ShapeModel
from .vector_batch import ChainSettings, chain_solve, result_arrays, tip_solves


@dataclass
class BatchResult:
    """Results of a batch, one row per configuration in the caller's order (numpy arrays, SI,
    base frame). ``len(result)`` is the number of configurations K."""

    unknowns: np.ndarray
    """(K, n_z) unknowns (usable as guesses)."""
    tip_position: np.ndarray
    """(K, 3) tip positions [m]."""
    tip_rotation: np.ndarray
    """(K, 3, 3) tip rotations."""
    residual_norm: np.ndarray
    """(K,) max-abs residual at the result [1/m]."""
    converged: np.ndarray
    """(K,) bool: ``status == CONVERGED`` (residual <= tolerance, finite, stable branch)."""
    solve_time_s: float
    """Wall time of the solves [s] (the chain and the cold re-solves, or the mapped call);
    validation and ordering are in ``timings``."""
    stage: np.ndarray | None = None
    """(K,) int: the chained warm step's stage that returned the row (0: chord steps with the
    carried Jacobian, 1: a fresh Jacobian then chord steps, 2: the full solve from the
    neighbour's z), 3: re-solved cold after the chain missed, -1: solved on its own (not chained:
    from its guess, or cold because its load number is above ``ChainSettings.max_load_number``)."""
    chord_steps: np.ndarray | None = None
    """(K,) int: chord steps of the returning stage (-1 where none: stages 2, 3, -1)."""
    status: np.ndarray | None = None
    """(K,) int: the ``SolveStatus`` code of each row (``ctr_casadi.numerics.status``)."""
    invalid_input_bits: np.ndarray | None = None
    """(K,) int: the ``layout.validity.InvalidInput`` bits of each row (0: valid)."""
    method: str = "map"
    """"chain" (generated warm-step chain), "guesses" (generated solve from each guess) or "map"
    (CasADi virtual machine)."""
    timings: dict = field(default_factory=dict)
    """Wall times [s]: "validation_s", "ordering_s", "chain_s", "retry_s" (the cold solves after the
    chain); for the chain also "chain_cpu_s" (thread CPU time of each chunk), "chain_failed" (rows
    the chain did not converge) and "not_chained" (rows over the load-number limit)."""

    def __len__(self) -> int:
        return len(self.converged)


def actuation_array(actuations, model: ShapeModel) -> np.ndarray:
    """``actuations`` as a validated (K, 2n) float array: from a (K, 2n) array [alpha | beta],
    or (compatibility) from a sequence of ``Actuation``."""
    n = model.n_tubes
    if not isinstance(actuations, np.ndarray):
        items = list(actuations)
        for k, actuation in enumerate(items):
            if not isinstance(actuation, Actuation):
                raise ValueError(f"actuations[{k}] must be a ctr_casadi.Actuation (or pass a (K, {2 * n}) array), "
                                 f"got {type(actuation).__name__}")
            if len(actuation.alpha) != n or len(actuation.beta) != n:
                try:
                    actuation.validate_for(model.robot)
                except ValueError as error:
                    raise ValueError(f"actuations[{k}]: {error}") from None
        actuations = np.array([a.alpha + a.beta for a in items], dtype=float).reshape(len(items), 2 * n)
    if actuations.ndim >= 1 and len(actuations) == 0:
        raise ValueError("actuations must contain at least one configuration")
    return np.ascontiguousarray(validate_actuations(actuations, model.robot))


def _encoded(layout, loads, label: str) -> np.ndarray:
    """The load vector of one ``Loads`` (or None), its errors named by ``label``."""
    try:
        return layout.encode(loads or Loads())
    except ValueError as error:
        raise ValueError(f"{label}: {error}") from None


def load_array(loads, model: ShapeModel, Q: np.ndarray) -> np.ndarray:
    """The load vectors of a batch: (n_w,) for one load, (K, n_w) for one per configuration;
    from None, a ``Loads``, a sequence of ``Loads``/None, or an array. Checked: finite, and every
    point-force slot on the exposed robot of its configuration."""
    layout, K = model.load_layout, len(Q)
    try:
        if loads is None or isinstance(loads, Loads):
            W = _encoded(layout, loads, "loads")
        elif isinstance(loads, np.ndarray):
            W = np.asarray(loads, dtype=float)
        else:
            items = list(loads)
            if len(items) != K:
                raise ValueError(f"loads must be one Loads, a load vector, or one per actuation ({K}), got {len(items)}")
            W = np.array([_encoded(layout, item, f"loads[{k}]") for k, item in enumerate(items)])
    except (TypeError, AttributeError):
        raise ValueError("loads must be None, a Loads, a sequence of Loads or a load-vector array") from None
    if W.shape not in ((layout.size,), (K, layout.size)):
        raise ValueError(f"loads must have shape ({layout.size},) or ({K}, {layout.size}), got {W.shape}")
    rows = np.broadcast_to(W, (K, layout.size))
    finite = np.isfinite(rows).all(axis=1)
    if not finite.all():
        raise ValueError(f"loads[{int(np.flatnonzero(~finite)[0])}] must be finite")
    exposed = model.robot.tubes[0].length - Q[:, model.n_tubes]
    for slot in range(layout.point_force_slots):
        s = rows[:, layout.slot_position(slot)]
        bad = np.flatnonzero((s < 0) | (s > exposed))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"loads[{k}]: point-force slot {slot} is at s = {s[k]} m, outside the exposed robot "
                             f"[0, {exposed[k]}] m of actuations[{k}]")
    return np.ascontiguousarray(W)


def guess_array(guesses, K: int, n_z: int) -> np.ndarray | None:
    """None, or ``guesses`` (one for all, or (K, n_z)) as a (K, n_z) array."""
    if guesses is None:
        return None
    G = np.asarray(guesses, dtype=float)
    if G.ndim == 1:
        G = np.tile(G, (K, 1))
    if G.shape != (K, n_z):
        raise ValueError(f"guesses must have shape ({K}, {n_z}) or ({n_z},), got {G.shape}")
    if not np.all(np.isfinite(G)):
        raise ValueError("guesses must be finite")
    return np.ascontiguousarray(G)


_MAP_CACHE_ATTRIBUTE = "_batch_map_cache"


def _mapped(owner, function: ca.Function, settings: CodegenSettings, size: int, threads: int) -> ca.Function:
    """``function.map(size, "thread", threads)``, cached on ``owner`` per solve settings (every
    solve Function of a model has the same name: the name alone would reuse another settings' map)."""
    cache = owner.__dict__.setdefault(_MAP_CACHE_ATTRIBUTE, {})
    key = (solve_settings(settings), function.name(), size, threads)
    if key not in cache:
        cache[key] = function.map(size, "thread", threads)
    return cache[key]


def map_solve(model: ShapeModel, Q, W, guesses, threads: int, settings: CodegenSettings | None) -> dict:
    """The solve Function of ``settings`` mapped over the rows in CasADi's virtual machine."""
    settings = settings or CodegenSettings()
    function = solve_functions(model, settings)["solve_tip"]
    K, p = len(Q), model.robot.design_vector()
    columns_w = W.T if W.ndim == 2 else np.tile(W[:, None], (1, K))
    cold = np.full((1, K), float(guesses is None))
    if guesses is None:
        guesses = np.array([model.default_guess(q, columns_w[:, k], p) for k, q in enumerate(Q)]).reshape(K, -1)
    args = [Q.T, columns_w] + ([] if settings.specialize else [np.tile(p[:, None], (1, K))]) + [guesses.T, cold]
    named = dict(zip(function.name_out(), _mapped(model, function, settings, K, threads).call(args)))
    z, position, rotation, norm = (named[k] for k in ("z", "tip_position", "tip_rotation", "residual_norm"))
    out = result_arrays(K, model.n_unknowns)
    out["z"][:] = np.asarray(z).T.reshape(K, -1)
    out["tip_position"][:] = np.asarray(position).T
    out["tip_rotation"][:] = np.asarray(rotation).reshape(3, K, 3).transpose(1, 2, 0).reshape(K, 9)
    out["residual_norm"][:] = np.asarray(norm).ravel()
    for name in ("converged", "status", "invalid_input_bits"):
        out[name][:] = np.asarray(named[name]).ravel()
    out["stage"][:] = out["chord_steps"][:] = -1
    return out


def solve_batch(model, actuations, loads=None, guesses=None, threads: int = 2,
                settings: CodegenSettings | None = None, chain: ChainSettings | None = None,
                weights=None) -> BatchResult:
    """Solve every configuration of ``actuations`` under ``loads`` (module docstring).

    ``model``: a ``GeneratedModel`` (compiled C through ctypes) or a ``ShapeModel`` (its compiled
    library where the compiled backend runs and ``settings`` is None, else CasADi's virtual machine). ``actuations``: (K, 2n) array [alpha | beta], or a sequence of
    ``Actuation``. ``loads``: None, one ``Loads`` or load vector (n_w,), a (K, n_w) array, or one
    ``Loads`` per configuration. ``guesses``: None, one guess for all, or (K, n_z); with a
    ``GeneratedModel`` they switch the chain off (each row is solved from its guess).
    ``settings`` (tolerance, max_iter, ...) apply to a ``ShapeModel`` only; a ``GeneratedModel``
    uses the settings it was generated with. ``chain`` (``ChainSettings``: order, the load-number
    limit of chaining, cold retries) and ``weights`` (2n positive weights of the Hilbert order;
    default: measured sensitivities) apply to the chain only.
    """
    if isinstance(model, GeneratedModel):
        shape_model = model.model
    elif isinstance(model, ShapeModel):
        shape_model = model
    else:
        raise ValueError(f"model must be a ShapeModel or GeneratedModel, got {type(model).__name__}")
    if isinstance(threads, bool) or int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    chain = ChainSettings() if chain is None else chain
    if not isinstance(chain, ChainSettings):
        raise ValueError(f"chain must be a ChainSettings or None, got {type(chain).__name__}")
    threads = int(threads)
    if isinstance(model, ShapeModel) and settings is None:  # after the checks: this may build it
        library = compiled_library(model)
        model = model if library is None else library
    start = time.perf_counter()
    Q = actuation_array(actuations, shape_model)
    W = load_array(loads, shape_model, Q)
    G = guess_array(guesses, len(Q), shape_model.n_unknowns)
    if weights is not None:
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (Q.shape[1],) or not np.all(np.isfinite(weights)) or np.any(weights <= 0):
            raise ValueError(f"weights must be {Q.shape[1]} positive numbers, got {weights!r}")
    timings = {"validation_s": time.perf_counter() - start}
    start = time.perf_counter()
    if isinstance(model, ShapeModel):
        # the model's own policy (model.settings) unless the caller's settings say otherwise
        out, method = map_solve(model, Q, W, G, threads, codegen_settings(model) if settings is None else settings), "map"
    elif G is not None or shape_model.n_unknowns == 0:
        out, method = result_arrays(len(Q), shape_model.n_unknowns), "guesses"
        tip_solves(model, np.arange(len(Q)), Q, W, G, out, threads)
    else:
        out, chain_timings = chain_solve(model, Q, W, threads, chain, weights)
        method = "chain"
        timings.update(chain_timings)
    elapsed = time.perf_counter() - start
    K = len(Q)
    return BatchResult(
        unknowns=out["z"], tip_position=out["tip_position"],
        tip_rotation=np.ascontiguousarray(out["tip_rotation"].reshape(K, 3, 3).transpose(0, 2, 1)),
        residual_norm=out["residual_norm"], converged=out["converged"] > 0.5, stage=out["stage"].astype(int),
        chord_steps=out["chord_steps"].astype(int), method=method, timings=timings,
        status=out["status"].astype(int), invalid_input_bits=out["invalid_input_bits"].astype(int),
        solve_time_s=elapsed - timings.get("ordering_s", 0.0),
    )
