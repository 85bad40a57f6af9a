"""A controller's worst case: the latency tail of the warm step over random actuator walks.

    python -m ctr_casadi.bench.tail [--quick] [--steps 100000] [--models LABEL ...]
        [--robots LABEL ...] [--no-python] [--costs-only] [--build-dir DIR] [--output FILE]

For each robot of ``walks.walk_robots`` (Table 2 and Table 5, under load) and each model of
``TAIL_MODELS`` it times, per step, over one random actuator walk (``walks.random_walk``):

- the C ``<name>_warm_step`` in the pure C harness (carrygood mode: z and J from the latest converged call,
  each call timed with clock_gettime, no Python in the loop), in the default library (the
  full-solve fallback on) and in the bounded one (``CodegenSettings.warm_step_full_solve=False``:
  at most ``warm_step_bound`` evaluations, a miss reported as ITERATION_LIMIT);
- ``model.solve(actuation, loads, guess=previous.unknowns)`` through the default (compiled)
  backend, from Python.

A floor row per robot, model and clock times ``<name>_graph`` (one residual evaluation: the same
operations on every call) at the walk's roots: the tail this machine puts on a constant workload,
below which no warm-step ratio can go.

Each row gives p50, p99, p99.9 and max, their ratios to the median, which stage the steps above
p99 and the slowest step took (0 chord, 1 fresh Jacobian, 2 full solve), and the residual and
Jacobian evaluations per step (from each step's stage and chord steps). ``costs`` adds, per model
on the benchmark's 200-step path, the C cost of one residual and of one Jacobian evaluation and the
warm step's ratio to them, with the carried z (carry) and with z extrapolated from the previous
steps by the caller (carry2 / carry3 / carry4: linearly, quadratically, cubically).
``--costs-only`` runs that table alone (a minute once the libraries are built). Timings are
reported, never asserted.
"""

from __future__ import annotations

import argparse
import sys
import itertools
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..codegen import CodegenSettings, GeneratedModel, backend, default_build_dir, generate
from ..policy.warm_step import warm_step_bound, warm_step_evaluations
from ..description.robot import Actuation
from ..models.base import ShapeModel
from .cases import MODEL_CASES, actuation_path, codegen_directions
from .harness import compile_harness, records, run_harness
from .walks import WalkRobot, WalkSettings, random_walk, walk_robots

#: The controller models whose tail is measured (labels of ``cases.MODEL_CASES``).
TAIL_MODELS = ("PCS o2, 5 pcs, 0 slots", "Cosserat, 12 steps, 0 slots")
#: ``--quick``: one model, a short walk.
QUICK_WALK = WalkSettings(steps=2000)
#: The guesses of the cost table (the harness's modes): the previous z, its linear, quadratic and
#: cubic extrapolation from the previous steps.
PREDICTORS = ("carry", "carry2", "carry3", "carry4")
#: The library variants of a model: the default one and the bounded warm step.
VARIANTS = {"default": {}, "bounded": {"warm_step_full_solve": False}}


def libraries(model: ShapeModel, label: str, build_dir: Path, variants=tuple(VARIANTS)) -> dict[str, GeneratedModel]:
    """The model's library per variant (found in the cache or built), as the benchmark builds them."""
    return {name: generate(model, out_dir=build_dir, derivative_directions=codegen_directions(label),
                           **VARIANTS[name]) for name in variants}


def percentiles(times_us: np.ndarray) -> dict:
    """p50 (median), p99, p99.9 (nearest rank) and max of per-step times [us]."""
    ordered = np.sort(times_us)
    rank = lambda q: ordered[max(int(np.ceil(q * len(ordered))) - 1, 0)]
    return {"p50": float(np.median(ordered)), "p99": float(rank(0.99)), "p99.9": float(rank(0.999)),
            "max": float(ordered[-1])}


def tail_cells(times_us: np.ndarray, stages: np.ndarray) -> dict:
    """The percentiles, their ratios to the median and the stages of the tail steps (above p99)
    and of the slowest step; ``stages`` per step (-1: unknown, e.g. a step that failed)."""
    cells = percentiles(times_us)
    above = stages[times_us > cells["p99"]]
    cells.update({"p99.9 / p50": cells["p99.9"] / cells["p50"], "max / p50": cells["max"] / cells["p50"],
                  "stages 0/1/2": _counts(stages), "stages above p99": _counts(above),
                  "slowest step's stage": int(stages[int(np.argmax(times_us))])})
    return cells


def _counts(stages: np.ndarray) -> str:
    text = "/".join(str(int((stages == s).sum())) for s in range(3))
    cold, failed = int((stages == 3).sum()), int((stages < 0).sum())
    return text + (f" (+{cold} cold, stage 3)" if cold else "") + (f" (+{failed} failed)" if failed else "")


def evaluation_cells(stages: np.ndarray, chord_steps: np.ndarray, settings: CodegenSettings) -> dict:
    """Residual and Jacobian evaluations per step (mean / max) over the steps that returned from a
    chord stage (stage 2 counts its own iterations: left out, its steps counted in the stages)."""
    counts = np.array([warm_step_evaluations(int(s), int(c), settings) for s, c in zip(stages, chord_steps)
                       if s in (0, 1)]).reshape(-1, 2)
    bound, ranked = warm_step_bound(settings), percentiles(counts[:, 0])
    return {"residuals per step (mean / max)": f"{counts[:, 0].mean():.2f} / {counts[:, 0].max()}",
            "residuals p50 / p99 / p99.9": " / ".join(f"{ranked[k]:.0f}" for k in ("p50", "p99", "p99.9")),
            "Jacobians per step (mean / max)": f"{counts[:, 1].mean():.3f} / {counts[:, 1].max()}",
            "bound (residuals / Jacobians)": "none (full solve on)" if bound is None else "{} / {}".format(*bound)}


def _start_root(generated: GeneratedModel, where: WalkRobot) -> np.ndarray:
    solution = generated.solve(Actuation.from_q(np.array(where.start)), where.loads)
    if not solution.converged:
        raise RuntimeError(f"the walk's start of {where.label} did not converge ({solution.reason})")
    return solution.unknowns


def _walk_records(generated: GeneratedModel, where: WalkRobot, walk: np.ndarray) -> list[dict]:
    """The warm step's input rows along ``walk``: each step's q, the robot's loads and design, the
    walk's start root as z0 and J0 = 0 (the harness carries z and J from there)."""
    model = generated.model
    _, w, p = model.encode(Actuation.from_q(walk[0]), where.loads)
    n_z, z = model.n_unknowns, _start_root(generated, where)
    return [{"q": q, "w": w, "p": p, "z0": z, "J0": np.zeros((n_z, n_z))} for q in walk]


def c_tail(harness: Path, generated: GeneratedModel, where: WalkRobot, walk: np.ndarray, clock: str = "wall") -> dict:
    """The C warm step along ``walk`` in the harness (carrygood mode: z and J from the latest
    converged step, as a controller keeps its last good state after a miss), per-step times on ``clock``
    (wall: CLOCK_MONOTONIC, preemption included; cpu: the thread's CPU time, the step's own work)."""
    rows = _walk_records(generated, where, walk)
    load = os.getloadavg()
    stats, out = run_harness(harness, generated, "warm_step", records(generated, "warm_step", rows), "carrygood", 1,
                             clock, with_times=True)
    stages, chord = out["stage"][:, 0].astype(int), out["chord_steps"][:, 0].astype(int)
    converged = int((out["converged"][:, 0] > 0.5).sum())
    cells = tail_cells(stats["times_us"], stages)
    cells.update(evaluation_cells(stages, chord, generated.settings))
    cells.update({"converged": f"{converged}/{len(walk)}", "load": (*load, *os.getloadavg())})
    return cells


def floor_tail(harness: Path, generated: GeneratedModel, where: WalkRobot, walk: np.ndarray, clock: str = "wall") -> dict:
    """The machine's own tail: ``<name>_graph`` (one residual evaluation, the same operations on
    every call) at the walk's roots, timed per call in the harness on ``clock``. A warm step's
    tail ratios cannot be smaller than this constant workload's, whatever the step does."""
    rows = _walk_records(generated, where, walk)
    _, out = run_harness(harness, generated, "warm_step", records(generated, "warm_step", rows), "carrygood", 1)
    at_roots = [{"z": out["z"][k], "q": row["q"], "w": row["w"], "p": row["p"]} for k, row in enumerate(rows)]
    load = os.getloadavg()
    stats, _ = run_harness(harness, generated, "graph", records(generated, "graph", at_roots), "fixed", 1, clock,
                           with_times=True)
    cells = percentiles(stats["times_us"])
    cells.update({"p99.9 / p50": cells["p99.9"] / cells["p50"], "max / p50": cells["max"] / cells["p50"],
                  "converged": "n/a", "load": (*load, *os.getloadavg())})
    return cells


def python_tail(generated: GeneratedModel, where: WalkRobot, walk: np.ndarray) -> dict:
    """Warm ``model.solve`` along ``walk`` through the default backend serving ``generated``, from
    the latest converged step's unknowns."""
    model, loads = generated.model, where.loads
    backend.use_library(model, generated)
    actuations = [Actuation.from_q(q) for q in walk]
    guess = _start_root(generated, where)
    times, stages, converged = np.empty(len(walk)), np.empty(len(walk), dtype=int), 0
    load = os.getloadavg()
    for k, actuation in enumerate(actuations):
        start = time.perf_counter()
        solution = model.solve(actuation, loads, guess=guess)
        times[k] = time.perf_counter() - start
        guess = solution.unknowns if solution.converged else guess
        stages[k] = int(solution.strategy[-1]) if solution.strategy.startswith("warm-step-") else -1
        converged += solution.converged
    cells = tail_cells(times * 1e6, stages)
    cells.update({"converged": f"{converged}/{len(walk)}", "load": (*load, *os.getloadavg())})
    return cells


def costs(harness: Path, generated: GeneratedModel, steps: int = 200, repeats: int = 5) -> dict:
    """On the benchmark's path (Table 2, Table 3 forces): the C cost [us, median] of one residual
    (``<name>_graph``) and one Jacobian (``<name>_shooting_jacobian``) at the path's roots, and the
    warm step's median and residuals per step in each mode of ``PREDICTORS``."""
    from ..description import presets
    model, loads = generated.model, presets.table3_loads()
    inputs = [dict(zip("qwp", model.encode(a, loads))) for a in actuation_path(steps)]
    n_z, z = model.n_unknowns, generated.solve(actuation_path(1)[0], loads).unknowns
    rows = [{**x, "z0": z, "J0": np.zeros((n_z, n_z))} for x in inputs]
    cells = {}
    for mode in PREDICTORS:
        stats, out = run_harness(harness, generated, "warm_step", records(generated, "warm_step", rows), mode, repeats)
        stages, chord = out["stage"][1:, 0].astype(int), out["chord_steps"][1:, 0].astype(int)
        counts = [warm_step_evaluations(int(s), int(c), generated.settings) for s, c in zip(stages, chord) if s < 2]
        cells[f"warm step, {mode} [us]"] = stats["median_us"]
        cells[f"residuals per step, {mode}"] = float(np.mean([c[0] for c in counts]))
        cells[f"stages 0/1/2, {mode}"] = _counts(stages)
        roots = out["z"]
    at_roots = [{**x, "z": roots[k]} for k, x in enumerate(inputs)]
    for role, key in (("graph", "one residual [us]"), ("shooting_jacobian", "one Jacobian [us]")):
        stats, _ = run_harness(harness, generated, role, records(generated, role, at_roots), "fixed", repeats)
        cells[key] = stats["median_us"]
    cells["Jacobian / residual"] = cells["one Jacobian [us]"] / cells["one residual [us]"]
    for mode in PREDICTORS:
        cells[f"warm step / residual, {mode}"] = cells[f"warm step, {mode} [us]"] / cells["one residual [us]"]
    return cells


#: Columns of the tail table: (key, format).
TAIL_COLUMNS = [("converged", "{}"), ("p50", "{:.1f}"), ("p99", "{:.1f}"), ("p99.9", "{:.1f}"), ("max", "{:.1f}"),
                ("p99.9 / p50", "{:.2f}"), ("max / p50", "{:.2f}"), ("stages 0/1/2", "{}"),
                ("stages above p99", "{}"), ("slowest step's stage", "{}"),
                ("residuals per step (mean / max)", "{}"), ("residuals p50 / p99 / p99.9", "{}"),
                ("Jacobians per step (mean / max)", "{}"),
                ("bound (residuals / Jacobians)", "{}"), ("load", "{:.2f} -> {:.2f}")]
#: Columns of the cost table.
COST_COLUMNS = [("one residual [us]", "{:.1f}"), ("one Jacobian [us]", "{:.1f}"), ("Jacobian / residual", "{:.1f}")] + [
    column for mode in PREDICTORS for column in ((f"warm step, {mode} [us]", "{:.1f}"),
                                                 (f"warm step / residual, {mode}", "{:.1f}"),
                                                 (f"residuals per step, {mode}", "{:.2f}"),
                                                 (f"stages 0/1/2, {mode}", "{}"))]


def _format(row: dict, key: str, kind: str) -> str:
    value = row.get(key)
    if value is None:
        return "n/a"
    if key == "load":  # 1-min load average before -> after the run
        return kind.format(value[0], value[3])
    return kind.format(value)


def tail_table(rows: list[dict], cost_rows: list[dict], walk: WalkSettings, cost_steps: int = 200) -> str:
    """The tail table (one row per robot, model and runner; times in us) and the cost table."""
    lines = [f"Random actuator walks of {walk.steps} steps (Gaussian increments, {walk.alpha_step} rad and "
             f"{walk.beta_step * 1e3:g} mm standard deviation per joint and step, seed {walk.seed}); per-step "
             "times [us] (C rows: wall = CLOCK_MONOTONIC, preemption included; cpu = the thread's CPU time); "
             "stages: 0 chord with the carried J, 1 fresh Jacobian, 2 full solve, 3 cold solve (-1 failed); "
             "residuals per step over the stage 0/1 steps; load: the 1-min load average before -> after.", "",
             "| robot | model | runner | " + " | ".join(k for k, _ in TAIL_COLUMNS) + " |",
             "|---|---|---|" + "---|" * len(TAIL_COLUMNS)]
    lines += [f"| {r['robot']} | {r['model']} | {r['runner']} | "
              + " | ".join(_format(r, k, f) for k, f in TAIL_COLUMNS) + " |" for r in rows]
    text = "\n".join(lines) + "\n"
    return text + ("\n" + cost_table(cost_rows, cost_steps) if cost_rows else "")


def cost_table(cost_rows: list[dict], cost_steps: int = 200) -> str:
    """The cost table: one row per model (``costs``)."""
    lines = [f"Evaluation costs on the benchmark's {cost_steps}-step path (Table 2, Table 3 forces), C "
             "harness medians [us]; carry: z and J carried; carry2 / carry3 / carry4: z extrapolated linearly / "
             "quadratically / cubically from the previous steps (by the caller, here the harness: no change to "
             "the generated step).", "",
             "| model | " + " | ".join(k for k, _ in COST_COLUMNS) + " |", "|---|" + "---|" * len(COST_COLUMNS)]
    lines += [f"| {r['model']} | " + " | ".join(_format(r, k, f) for k, f in COST_COLUMNS) + " |" for r in cost_rows]
    return "\n".join(lines) + "\n"


def run_costs(harness: Path, build_dir: Path, cases: dict, cost_path=(200, 5)) -> list[dict]:
    """The cost rows alone (``costs`` of each model's default library on the Table 2 robot)."""
    robot = next(where.robot for where in walk_robots() if where.label == "Table 2")
    rows = []
    for label, make in cases.items():
        print(f"costs: {label} ...", flush=True)
        generated = libraries(make(robot), label, build_dir, ("default",))["default"]
        rows.append({"model": label, **costs(harness, generated, *cost_path)})
    return rows


def run_tail(harness: Path, build_dir: Path, walk_settings: WalkSettings, cases: dict | None = None, robots=None,
             python: bool = True, variants=tuple(VARIANTS), clocks=("wall", "cpu"), cost_path=(200, 5)
             ) -> tuple[list[dict], list[dict]]:
    """(tail rows, cost rows) for every robot (labels; default all) and model (label -> a
    function of the robot; default ``TAIL_MODELS``); ``cost_path``: (steps, repeats) of ``costs``."""
    cases = cases or {label: MODEL_CASES[label] for label in TAIL_MODELS}
    rows, cost_rows = [], []
    for where in walk_robots():
        if robots is not None and where.label not in robots:
            continue
        walk = random_walk(where, walk_settings)
        for label, make in cases.items():
            model = make(where.robot)
            built = libraries(model, label, build_dir, variants)
            for (variant, generated), clock in itertools.product(built.items(), clocks):
                print(f"tail: {where.label}, {label}, C {variant}, {clock} clock ...", flush=True)
                cells = c_tail(harness, generated, where, walk, clock)
                rows.append({"robot": where.label, "model": label, "runner": f"C warm step, {variant}, {clock}",
                             **cells})
            if "default" in built:
                for clock in clocks:
                    print(f"tail: {where.label}, {label}, C residual (the machine's floor), {clock} clock ...", flush=True)
                    cells = floor_tail(harness, built["default"], where, walk, clock)
                    rows.append({"robot": where.label, "model": label,
                                 "runner": f"C one residual, fixed work (floor), {clock}", **cells})
            if python and "default" in built:
                print(f"tail: {where.label}, {label}, model.solve ...", flush=True)
                cells = python_tail(built["default"], where, walk)
                rows.append({"robot": where.label, "model": label, "runner": "model.solve warm (Python)", **cells})
            if where.label == "Table 2" and "default" in built:
                cost_rows.append({"model": label, **costs(harness, built["default"], *cost_path)})
    return rows, cost_rows


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m ctr_casadi.bench.tail", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"smoke run: {TAIL_MODELS[0]!r}, {QUICK_WALK.steps} steps")
    parser.add_argument("--steps", type=int, default=None, help="steps per walk (default 100000, quick 2000)")
    parser.add_argument("--models", nargs="+", default=None, metavar="LABEL", choices=list(MODEL_CASES),
                        help="model labels (default: " + ", ".join(repr(m) for m in TAIL_MODELS) + ")")
    parser.add_argument("--robots", nargs="+", default=None, metavar="LABEL", choices=["Table 2", "Table 5"])
    parser.add_argument("--no-python", action="store_true", help="skip the model.solve rows")
    parser.add_argument("--costs-only", action="store_true",
                        help="only the cost table on the 200-step path (no walks: --steps, --robots and --no-python "
                             "do not apply); written to <build dir>/costs.md unless --output")
    parser.add_argument("--build-dir", type=Path, default=None, help="libraries (default: the build cache)")
    parser.add_argument("--output", type=Path, default=None, help="Markdown file (default <build dir>/tail.md)")
    return parser


def main(argv=None) -> str:
    """Run the tail benchmark; returns the Markdown (also printed and written)."""
    args = _parser().parse_args(argv)
    try:
        steps = {} if args.steps is None else {"steps": args.steps}
        walk = replace(QUICK_WALK if args.quick else WalkSettings(), **steps)
    except ValueError as error:  # one line on stderr, exit 2
        print(f"python -m ctr_casadi.bench.tail: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    models = args.models or (TAIL_MODELS[:1] if args.quick else TAIL_MODELS)
    build_dir = args.build_dir or default_build_dir()
    harness = compile_harness(build_dir, CodegenSettings().resolved_compiler())
    cases = {label: MODEL_CASES[label] for label in models}
    if args.costs_only:
        text = "## Evaluation costs\n\n" + cost_table(run_costs(harness, build_dir, cases))
    else:
        text = "## Latency tail\n\n" + tail_table(*run_tail(harness, build_dir, walk, cases, args.robots,
                                                             not args.no_python), walk)
    print(text)
    output = args.output or build_dir / ("costs.md" if args.costs_only else "tail.md")
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(text)
    print(f"written to {output}")
    return text


if __name__ == "__main__":
    main()
