"""The compiled batch paths of ``solve_batch``, on numpy arrays only (no per-configuration Python
object): the chained warm step in neighbour order, and independent solves from given guesses.

The chain (``chain_solve``):

1. orders the K configurations along a weighted Hilbert curve (``ordering``), so each starts
   warm from its predecessor;
2. cuts the order into one contiguous chunk per thread;
3. runs each chunk through ``<name>_batch_chain`` (``policy.batch_chain``), one foreign call per
   block of B configurations, the carry (z, J) passed from block to block. A C-contiguous (K, m)
   array's block of B rows IS the m x B column-major input or output of that call, so blocks
   are passed and written in place by pointer; the threads' calls run in parallel (ctypes
   releases the GIL);
4. solves cold (``<name>_solve_tip`` from the default guess, as ``GeneratedModel.solve``) the
   rows the chain skipped because their load number exceeds ``ChainSettings.max_load_number``,
   and re-solves cold whatever the chain did not converge;
5. returns the rows in the caller's order.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..codegen import BATCH_CHAIN_OUTPUTS, CompiledFunction, GeneratedModel, with_batch_chain
from ..description.validation import flag, number, one_of, setting, validate_fields
from .ordering import hilbert_order, sensitivity_weights

#: How the rows are ordered for the chain.
ORDERS = ("hilbert", "given")


@dataclass(frozen=True)
class ChainSettings:
    """How ``solve_batch`` chains a generated library's warm step over a batch."""

    order: str = setting("hilbert", one_of(*ORDERS))
    """"hilbert": along a Hilbert curve of the actuation space, weighted by sensitivity
    (``ordering``), so each row starts warm from a neighbour; "given": the rows as they come
    (already a path)."""
    max_load_number: float = setting(10.0, number(0.0, finite=False))
    """Rows whose load number (``ShapeModel.load_number_function``) exceeds this are not chained
    but solved cold, as ``GeneratedModel.solve`` solves them: under large loads a robot can have
    several equilibria, and a warm start from a neighbour can follow another one than the cold
    solve's load continuation reaches. On 400 neighbouring Table 2 configurations under the Table 3
    forces scaled by 0.1 / 0.25 / 0.5 / 1 (load numbers 4-6 / 9-15 / 19-31 / 50-62; Cosserat, 4
    RK4 steps), 0 / 0 / 4 / 15 of the rows both converged ended on another equilibrium in the
    chain than in the cold solve. ``inf`` chains every row."""
    retry_cold: bool = setting(True, flag())
    """Re-solve cold (from the default guess) the rows the chain did not converge."""

    def __post_init__(self):
        validate_fields(self)

#: Per-configuration outputs of the chain, and the result arrays they are written into.
ROW_OUTPUTS = BATCH_CHAIN_OUTPUTS[2:]
#: Configurations of a batch solved first for the order's weights: one per this many ...
ROWS_PER_WEIGHT_SAMPLE = 256
#: ... and at most this many.
MAX_WEIGHT_SAMPLES = 16


def result_arrays(K: int, n_z: int) -> dict:
    """Zeroed result arrays of K rows, by chain output name (``tip_rotation`` as (K, 9):
    column-major 3 x 3 per row)."""
    widths = {"z": n_z, "tip_position": 3, "tip_rotation": 9}
    return {name: np.zeros((K, widths[name]) if name in widths else K) for name in ROW_OUTPUTS}


def _load_row(W: np.ndarray, i: int) -> np.ndarray:
    return W[i] if W.ndim == 2 else W


def tip_solves(generated: GeneratedModel, rows: np.ndarray, Q, W, guesses, out: dict, threads: int) -> None:
    """``<name>_solve_tip`` for each row index in ``rows`` (from ``guesses[i]``, or the model's
    default guess if ``guesses`` is None), in ``threads`` threads; results into ``out``
    (stage -1, chord steps -1)."""
    solve = generated.compiled("solve_tip")
    model, p = generated.model, generated.design_vector
    slot = {name: solve.index_in(name) for name in solve.name_in}
    o = {name: solve.index_out(name) for name in solve.name_out}
    vectors, scalars = ("z", "tip_position", "tip_rotation"), ("residual_norm", "converged", "status", "invalid_input_bits")

    def work(part):
        workspace = solve.workspace()
        inputs, outputs = workspace.inputs, workspace.outputs
        if "p" in slot:
            inputs[slot["p"]][:] = p
        for i in part:
            w = _load_row(W, i)
            inputs[slot["q"]][:] = Q[i]
            inputs[slot["w"]][:] = w
            inputs[slot["z0"]][:] = model.default_guess(Q[i], w, p) if guesses is None else guesses[i]
            inputs[slot["cold_start"]][:] = guesses is None
            workspace.run()
            for name in vectors:
                out[name][i] = outputs[o[name]]
            for name in scalars:
                out[name][i] = outputs[o[name]][0]
            out["stage"][i] = out["chord_steps"][i] = -1

    parts = [part for part in np.array_split(np.asarray(rows), max(1, threads)) if part.size]
    with ThreadPoolExecutor(max_workers=max(1, len(parts))) as pool:
        list(pool.map(work, parts))


def _partial_block(workspace, slots: dict, Qs, Ws, lo: int, hi: int, block: int, out: dict) -> None:
    """The last block of a chunk, shorter than B: padded with copies of its last row, computed
    into the workspace's own buffers and copied out."""
    own_q = workspace.inputs[slots["q"]].reshape(block, -1)
    workspace.bind_input(slots["q"], None)
    own_q[: hi - lo], own_q[hi - lo:] = Qs[lo:hi], Qs[hi - 1]
    if Ws.ndim == 2:
        own_w = workspace.inputs[slots["w"]].reshape(block, -1)
        workspace.bind_input(slots["w"], None)
        own_w[: hi - lo], own_w[hi - lo:] = Ws[lo:hi], Ws[hi - 1]
    for name in ROW_OUTPUTS:
        workspace.restore_output(name)
    workspace.run()
    for name in ROW_OUTPUTS:
        target = out[name][lo:hi]
        target[...] = workspace.outputs[slots[name]].reshape(block, -1)[: hi - lo].reshape(target.shape)


def _chain_chunk(chain: CompiledFunction, lo: int, hi: int, Qs, Ws, p, z_start, limit: float, out: dict) -> float:
    """Rows [lo, hi) of the ordered arrays through the chain, block by block, on a workspace of
    its own, starting from ``z_start`` and J = 0 (the first step takes a fresh Jacobian, or the
    full solve); returns the thread's CPU time [s]."""
    cpu = time.thread_time()
    workspace = chain.workspace()
    block = chain.sparsity_in[chain.index_in("q")].ncol
    slots = {name: chain.index_in(name) for name in chain.name_in}
    slots.update({name: chain.index_out(name) for name in ROW_OUTPUTS})
    if "p" in slots:
        workspace.inputs[slots["p"]][:] = p
    workspace.inputs[slots["max_load_number"]][:] = limit
    if Ws.ndim == 1:
        workspace.inputs[slots["w"]][:] = np.tile(Ws, block)  # one load for all: filled once
    z0, J0 = workspace.inputs[slots["z0"]], workspace.inputs[slots["J0"]]
    z0[:] = z_start
    z_last, J_last = (workspace.outputs[chain.index_out(name)] for name in ("z_last", "J_last"))
    for b0 in range(lo, hi, block):
        b1 = min(b0 + block, hi)
        if b1 - b0 < block:
            _partial_block(workspace, slots, Qs, Ws, b0, b1, block, out)
            break
        workspace.bind_input(slots["q"], Qs[b0:b1])
        if Ws.ndim == 2:
            workspace.bind_input(slots["w"], Ws[b0:b1])
        for name in ROW_OUTPUTS:
            workspace.bind_output(slots[name], out[name][b0:b1])
        workspace.run()
        z0[:], J0[:] = z_last, J_last  # the last converged (z, J) starts the next block
    return time.thread_time() - cpu


def batch_order(generated: GeneratedModel, Q, W, weights, threads: int) -> np.ndarray:
    """The weighted Hilbert order of the rows of Q; ``weights`` None: sensitivity weights from a
    few rows solved cold first (``ordering.sensitivity_weights``)."""
    if weights is None:
        count = min(MAX_WEIGHT_SAMPLES, max(1, len(Q) // ROWS_PER_WEIGHT_SAMPLE))
        rows = np.unique(np.linspace(0, len(Q) - 1, count).astype(int))
        sample = result_arrays(len(rows), generated.model.n_unknowns)
        tip_solves(generated, np.arange(len(rows)), Q[rows], W[rows] if W.ndim == 2 else W, None, sample, threads)
        ok = sample["converged"] > 0.5
        Ws = np.broadcast_to(W, (len(Q), W.shape[-1]))[rows][ok]
        span = Q.max(axis=0) - Q.min(axis=0)
        weights = sensitivity_weights(generated.model, Q[rows][ok], sample["z"][ok], Ws, generated.design_vector, span)
    return hilbert_order(Q, weights)


def chain_solve(generated: GeneratedModel, Q, W, threads: int, settings: ChainSettings, weights):
    """The chained warm step over every row (module docstring); returns (rows by output name in
    the caller's order, timings)."""
    chain = with_batch_chain(generated).compiled("batch_chain")
    model, K = generated.model, len(Q)
    timings = {}
    start = time.perf_counter()
    perm = batch_order(generated, Q, W, weights, threads) if settings.order == "hilbert" else np.arange(K)
    Qs = np.ascontiguousarray(Q[perm])
    Ws = np.ascontiguousarray(W[perm]) if W.ndim == 2 else np.ascontiguousarray(W)
    timings["ordering_s"] = time.perf_counter() - start
    out = result_arrays(K, model.n_unknowns)
    bounds = np.linspace(0, K, max(1, threads) + 1).astype(int)
    chunks = [(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:]) if hi > lo]
    p = generated.design_vector
    start = time.perf_counter()
    with ThreadPoolExecutor(max_workers=len(chunks)) as pool:
        futures = [pool.submit(_chain_chunk, chain, lo, hi, Qs, Ws, p, model.default_guess(Qs[lo], _load_row(Ws, lo), p),
                               settings.max_load_number, out) for lo, hi in chunks]
        timings["chain_cpu_s"] = [future.result() for future in futures]
    timings["chain_s"] = time.perf_counter() - start
    skipped = np.flatnonzero(out["stage"] == -1)
    failed = np.flatnonzero((out["converged"] < 0.5) & (out["stage"] != -1))
    start = time.perf_counter()
    tip_solves(generated, skipped, Qs, Ws, None, out, threads)
    if settings.retry_cold and failed.size:
        tip_solves(generated, failed, Qs, Ws, None, out, threads)
        out["stage"][failed] = 3
    timings["retry_s"] = time.perf_counter() - start
    timings["chain_failed"], timings["not_chained"] = int(failed.size), int(skipped.size)
    inverse = np.empty(K, dtype=np.int64)
    inverse[perm] = np.arange(K)
    return {name: value[inverse] for name, value in out.items()}, timings
