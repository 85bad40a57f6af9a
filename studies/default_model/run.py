"""The best default PCS model: tip error against Cosserat-160 and the generated C's cost, for PCS
orders 2 and 4 over pieces per section, on 24 loaded Table 2 and Table 5 configurations.

    python -m studies.default_model.run [--quick] [--output DIR] [--count N] [--no-codegen]

Configurations: the cold-start study's (``studies.cold_starts.configurations``, seed 0): random
actuations and random tip forces up to twice Table 3's, with and without gravity and a
distributed force, ``--count`` per robot (default 12). Reference: Cosserat with 160 RK4 steps per
segment, solved cold in the VM. Each PCS model is solved cold (``model.solve`` in the VM, the same
policy as the C); its error is J_e = |tip - reference tip| / l_1 [% of l_1], mean and max over
the configurations both solved. Cost: the generated C's cold ``<name>_solve_tip`` (through
``GeneratedModel.solve_tip``), the median over the configurations of the fastest of 3 calls,
models visited in turn, as a ratio to the default model (PCS order 2, 5 pieces) measured in the
same run. Every model keeps the default 2 point-force slots (unused here: skipped at no cost).
"""

from __future__ import annotations

import time

import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen.backend import using
from studies.cold_starts.configurations import configurations, study_robots
from studies.common import Progress, environment_note, parse_arguments, write_summary, write_table

NAME = "default_model"
#: The candidates (order, pieces per section); (2, 5) is today's default.
CANDIDATES = ((2, 1), (2, 2), (2, 3), (2, 5), (2, 8), (4, 1), (4, 2), (4, 3))
DEFAULT = (2, 5)
#: The issue's accuracy bar: mean J_e at most this [% of l_1].
MEAN_JE_LIMIT = 0.01


def _arguments(parser) -> None:
    parser.add_argument("--count", type=int, default=None, help="configurations per robot (default 12, quick 2)")
    parser.add_argument("--no-codegen", action="store_true", help="errors only, no generated C timing")


def label(order: int, pieces: int) -> str:
    return f"PCS order {order}, {pieces} piece{'s' if pieces > 1 else ''}"


def errors(robot, cases, reference, candidates, progress) -> list[dict]:
    """One row per (configuration, candidate): J_e [%] against the reference, both converged."""
    rows = []
    models = {c: cc.PCSModel(robot, pieces_per_section=c[1], order=c[0]) for c in candidates}
    for k, (actuation, case, loads) in enumerate(cases):
        with using("vm"):
            ref = reference.solve(actuation, loads)
            for c, model in models.items():
                sol = model.solve(actuation, loads)
                ok = bool(ref.converged and sol.converged)
                rows.append({"configuration": k, "load_case": case, "model": label(*c), "order": c[0], "pieces": c[1],
                             "converged": ok, "je_percent": 100 * float(np.linalg.norm(sol.tip_position - ref.tip_position)
                                                                        / ref.arc_length[-1]) if ok else float("nan")})
        progress.step()
    return rows


def c_costs(robot, cases, candidates, repeats: int = 3) -> dict:
    """{candidate: median over the cases of the fastest of ``repeats`` cold solve_tip calls [s]}."""
    libraries = {c: cc.codegen.generate(cc.PCSModel(robot, pieces_per_section=c[1], order=c[0]), with_jacobians=False)
                 for c in candidates}
    inputs = []
    for actuation, _, loads in cases:
        model = next(iter(libraries.values())).model
        q, w, _ = model.encode(actuation, loads)
        inputs.append((q, w))
    best = {c: np.full(len(inputs), np.inf) for c in candidates}
    for _ in range(repeats):  # models in turn, so that a noisy moment hits all of them alike
        for c, library in libraries.items():
            for k, (q, w) in enumerate(inputs):
                start = time.perf_counter()
                library.solve_tip(q, w)
                best[c][k] = min(best[c][k], time.perf_counter() - start)
    return {c: float(np.median(t)) for c, t in best.items()}


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    count = args.count or (2 if args.quick else 12)
    candidates = ((2, 2), (2, 5), (4, 1)) if args.quick else CANDIDATES
    steps = 20 if args.quick else 160
    rows, costs = [], {}
    for name, robot in study_robots().items():
        cases = configurations(robot, count, args.seed)
        reference = cc.CosseratModel(robot.robot, steps_per_segment=steps)
        robot_rows = errors(robot.robot, cases, reference, candidates, Progress(count, f"{name} errors", not args.no_progress))
        for row in robot_rows:
            row["robot"] = name
        rows += robot_rows
        if not (args.no_codegen or args.quick):
            costs[name] = c_costs(robot.robot, cases, candidates)
    table = []
    for c in candidates:
        values = np.array([r["je_percent"] for r in rows if r["model"] == label(*c) and r["converged"]])
        entry = {"model": label(*c), "order": c[0], "pieces": c[1], "converged": int(values.size),
                 "configurations": sum(1 for r in rows if r["model"] == label(*c)),
                 "mean_je_percent": float(values.mean()) if values.size else float("nan"),
                 "max_je_percent": float(values.max()) if values.size else float("nan")}
        for name, robot_costs in costs.items():
            entry[f"{name}_cold_c_ms"] = 1e3 * robot_costs[c]
            entry[f"{name}_cost_vs_default"] = robot_costs[c] / robot_costs[DEFAULT] if DEFAULT in robot_costs else float("nan")
        entry["meets_mean_limit"] = bool(entry["mean_je_percent"] <= MEAN_JE_LIMIT)
        table.append(entry)
    write_table(rows, args.output / "errors")
    write_table(table, args.output / "default_model", title="PCS candidates: J_e against Cosserat and cold C cost")
    summary = {"quick": bool(args.quick), "environment": environment_note(), "configurations_per_robot": count,
               "reference_steps_per_segment": steps, "table": table}
    write_summary(args.output, summary)
    for entry in table:
        print(f"{entry['model']:<22} mean J_e {entry['mean_je_percent']:.2g} %, max {entry['max_je_percent']:.2g} %"
              + "".join(f", {n} {entry[f'{n}_cold_c_ms']:.3g} ms" for n in costs))
    return summary


if __name__ == "__main__":
    main()
