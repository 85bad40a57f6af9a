"""The batch against what a user writes instead: ``cc.solve_batch`` over random Table 2
configurations against a loop of cold calls of a naive compiled solver.

    python -m studies.batch_vs_naive.run [--quick] [--output DIR] [--count N]

(``--quick``: 20 configurations, the naive solver in CasADi's VM: a smoke run, its times mean
nothing.)

The naive solver is what a user writes in twenty lines (issue 21): the PCS order 1, 5 pieces per
section residual of the package (``model.residual_function``) expanded into one unrolled SX graph,
CasADi's ``fast_newton`` on it (tolerance 1e-9, 30 iterations) from z = 0, generated as C, compiled
at -O2 and called through ``casadi.external``, one configuration per call, from Python. Its time is
the loop's wall time per configuration; its convergence is checked afterwards (not timed) with the
package's residual rule. The batch rows are ``cc.solve_batch(model, Q, loads)`` (its compiled
library, the chained warm step in Hilbert order, misses re-solved cold, 2 threads) on the default
``PCSModel`` and on order 4 / 1 piece / no point-force slots; the time is ``solve_time_s`` per
configuration (the ordering's time reported apart). The load is the workspace sweep's, 0.02 N
along -y on the innermost tube's tip. The naive loop runs before and after the batches, and the
ratio takes the faster of its two passes.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

import ctr_casadi as cc
from ctr_casadi.bench.cases import BATCH_LOADS, random_configurations
from ctr_casadi.codegen.functions import FunctionBuildSettings, compile_functions
from ctr_casadi.numerics.convergence import is_converged, residual_norm
from studies.common import environment_note, parse_arguments, write_summary, write_table

NAME = "batch_vs_naive"
TOLERANCE = 1e-9


def _arguments(parser) -> None:
    parser.add_argument("--count", type=int, default=None, help="random configurations (default 20000, quick 20)")


def naive_solver(model, backend: str = "auto") -> ca.Function:
    """``naive(qwp) -> z``: fast_newton from zero on the expanded SX residual, compiled at -O2
    (``backend`` "vm": not compiled, for ``--quick``: its C takes half a minute to compile)."""
    residual = model.residual_function.expand()
    z = ca.SX.sym("z", residual.sparsity_in(0))
    q, w, p = (ca.SX.sym(n, residual.sparsity_in(k)) for k, n in ((1, "q"), (2, "w"), (3, "p")))
    parameters = ca.vertcat(q, w, p)
    graph = ca.Function("naive_residual", [z, parameters], [residual(z, q, w, p)])
    newton = ca.rootfinder("naive_newton", "fast_newton", graph, {"abstol": TOLERANCE, "max_iter": 30})
    qwp = ca.MX.sym("qwp", parameters.sparsity())
    solve = ca.Function("naive_solve", [qwp], [newton(ca.DM.zeros(z.sparsity()), qwp)])
    built = compile_functions("naive_pcs_solver", {"solve": solve}, FunctionBuildSettings(backend=backend, optimization="-O2"))
    return built.functions["solve"]


def naive_loop(model, solver: ca.Function, Q: np.ndarray) -> dict:
    """The naive loop's time per configuration [s] and its converged count (checked afterwards)."""
    encoded = [model.encode(cc.Actuation.from_q(row), BATCH_LOADS) for row in Q]
    inputs = [np.concatenate(qwp) for qwp in encoded]
    start = time.perf_counter()
    solutions = [solver(x) for x in inputs]
    elapsed = time.perf_counter() - start
    converged = 0
    for z, (q, w, p) in zip(solutions, encoded):
        z = np.asarray(z, dtype=float).ravel()
        converged += is_converged(residual_norm(model.residual_function(z, q, w, p), z), TOLERANCE)
    return {"time_s": elapsed / len(Q), "converged": int(converged)}


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    count = args.count or (20 if args.quick else 20000)
    robot = cc.presets.table2()
    Q = random_configurations(count, robot, seed=args.seed)
    naive_model = cc.PCSModel(robot, pieces_per_section=5, order=1, point_force_slots=0)
    # --quick (the test suite's run) times nothing worth reading: the naive solver in the VM
    solver = naive_solver(naive_model, "vm" if args.quick else "auto")
    models = {"PCS order 2, 5 pieces (the default PCSModel)": cc.PCSModel(robot),
              "PCS order 4, 1 piece, 0 slots": cc.PCSModel(robot, pieces_per_section=1, order=4, point_force_slots=0)}
    for model in models.values():  # build (or find) the libraries before any timing
        cc.solve_batch(model, Q[:4], BATCH_LOADS)
    first = naive_loop(naive_model, solver, Q)
    rows = []
    for label, model in models.items():
        result = cc.solve_batch(model, Q, BATCH_LOADS)
        rows.append({"solver": f"solve_batch, {label}", "configurations": count,
                     "converged": int(result.converged.sum()), "per_configuration_us": 1e6 * result.solve_time_s / count,
                     "ordering_s": float(result.timings.get("ordering_s", 0.0)), "method": result.method})
    second = naive_loop(naive_model, solver, Q)
    naive = min(first["time_s"], second["time_s"])
    for row in rows:
        row["ratio_to_naive_loop"] = row["per_configuration_us"] / (1e6 * naive)
    rows.append({"solver": "naive loop: PCS order 1, 5 pieces, SX fast_newton from zero, casadi.external",
                 "configurations": count, "converged": min(first["converged"], second["converged"]),
                 "per_configuration_us": 1e6 * naive, "ordering_s": 0.0, "method": "loop",
                 "ratio_to_naive_loop": 1.0})
    write_table(rows, args.output / "batch_vs_naive", title="solve_batch against a naive compiled loop")
    summary = {"quick": bool(args.quick), "environment": environment_note(), "configurations": count,
               "naive_passes_us": [1e6 * first["time_s"], 1e6 * second["time_s"]], "rows": rows}
    write_summary(args.output, summary)
    for row in rows:
        print(f"{row['solver']:<80} {row['per_configuration_us']:.1f} us ({row['ratio_to_naive_loop']:.2f}x), "
              f"{row['converged']}/{count} converged")
    return summary


if __name__ == "__main__":
    main()
