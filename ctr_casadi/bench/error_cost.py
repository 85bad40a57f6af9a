"""Error against cost in generated C: PCS orders 1, 2 and 4 and Cosserat-RK4 on one path, what
unused point-force slots cost, and the operations of one piece.

    python -m ctr_casadi.bench.error_cost [--quick] [--rounds 3] [--output FILE] [--build-dir DIR]

The path is the benchmark's (``ctr_casadi.bench.actuation_path``: Table 2 robot, Table 3 tip
forces, 200 steps of alpha_i += 0.01 rad, beta_i -= 0.05 mm). Every model is generated
(``codegen.generate``; 64 derivative directions for PCS, 2 for Cosserat, as the benchmark; no tip
Jacobians) and its ``<name>_warm_step`` runs along the path carrying its Jacobian (the C
harness's "carry" mode). Cost: microseconds per warm step, the median of a run of the path, the
smallest over ``--rounds`` rounds that visit every library in turn, in thread CPU time (the
harness's "cpu" clock): on shared, loaded cores a single wall-clock run mostly measures the
neighbours. "One residual" is the warm step at an already converged z (one graph evaluation).
Error: the largest tip distance to Cosserat with 160 RK4 steps per segment over every 5th path
point, and J_e (% of l_1). The models have no point-force slots (Table 3 has tip forces only),
except in the slot rows: 2 slots with the zero-length segments skipped (the default) and
evaluated (``ShapeModel.skip_empty_segments = False``: the graph without the zero-length skip).

The slot rows also time the residual alone (one graph evaluation, a library of its own), the
work a zero-length segment adds to every Newton or chord step.

Writes Markdown (default ``<build folder>/error_cost.md``) and the numbers as JSON beside it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import time
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np

from ..codegen import CodegenSettings, FunctionBuildSettings, backend, compile_functions, default_build_dir, generate
from ..description import presets
from ..models.empty_segments import rate_at_zero_length
from ..models.cosserat import CosseratModel
from ..models.pcs import PCSModel
from .cases import DERIVATIVE_DIRECTIONS, actuation_path
from .harness import compile_harness, run_raw

REFERENCE_STEPS = 160
EVERY = 5


class _PCSEvaluatingEmptySegments(PCSModel):
    skip_empty_segments = False


class _CosseratEvaluatingEmptySegments(CosseratModel):
    skip_empty_segments = False


def _pcs(order, pieces, slots=0, skip=True):
    cls = PCSModel if skip else _PCSEvaluatingEmptySegments
    return lambda robot: cls(robot, pieces_per_section=pieces, order=order, point_force_slots=slots)


def _cosserat(steps, slots=0, skip=True):
    cls = CosseratModel if skip else _CosseratEvaluatingEmptySegments
    return lambda robot: cls(robot, steps_per_segment=steps, point_force_slots=slots)


def model_cases(quick: bool) -> list[tuple[str, str, str, object]]:
    """(label, family, group, constructor): the curve (0 slots), then the slot rows."""
    curve = {1: (5, 10, 20), 2: (3, 5, 10), 4: (2, 3, 5, 8)}
    steps = (3, 5, 8, 12, 20)
    slot_rows = [("PCS o2, 5 pcs", "PCS", 2, 5), ("PCS o4, 5 pcs", "PCS", 4, 5),
                 ("Cosserat RK4, 12 steps", "Cosserat", None, 12)]
    if quick:
        curve, steps, slot_rows = {1: (5,), 2: (5,), 4: (3, 5)}, (5, 8), slot_rows[1:2]
    cases = [(f"PCS o{o}, {n} pcs", "PCS", "curve", _pcs(o, n)) for o, counts in curve.items() for n in counts]
    cases += [(f"Cosserat RK4, {n} steps", "Cosserat", "curve", _cosserat(n)) for n in steps]
    for label, family, order, n in slot_rows:
        for suffix, skip in ((", 2 slots", True), (", 2 slots, empty segments evaluated", False)):
            ctor = _pcs(order, n, 2, skip) if family == "PCS" else _cosserat(n, 2, skip)
            cases.append((label + suffix, family, "slots", ctor))
    return cases


def path_reference(robot, loads, path, cache: Path) -> tuple[np.ndarray, np.ndarray]:
    """(indices, tips) of Cosserat-160 at every EVERY-th path point (cached in ``cache``)."""
    if cache.exists():
        data = np.load(cache)
        return data["index"], data["tips"]
    model = CosseratModel(robot, steps_per_segment=REFERENCE_STEPS, point_force_slots=0)
    index, tips, z = np.arange(0, len(path), EVERY), [], None
    with backend.using("vm"):  # a few solves: not worth compiling a Cosserat-160 library
        for k in index:
            solution = model.solve(path[k], loads, guess=z)
            if not solution.converged:
                raise RuntimeError(f"the Cosserat-{REFERENCE_STEPS} reference did not converge at path point {k}")
            z = solution.unknowns
            tips.append(solution.tip_position)
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, index=index, tips=np.array(tips))
    return index, np.array(tips)


def prepare(label, family, group, model, path, loads, reference, harness, build_dir) -> dict:
    """Generate the library, run the warm path once: errors, convergence, what to time."""
    generated = generate(model, out_dir=build_dir, derivative_directions=DERIVATIVE_DIRECTIONS[family],
                         with_jacobians=False)
    warm_step = generated.function("warm_step")
    backend.use_library(model, generated)  # model.solve (compiled backend) runs this library
    first = model.solve(path[0], loads)
    n_z = model.n_unknowns
    # (q, w, p, z0, J0): the carry mode replaces z0 and J0 from the second call on (J0 = 0 first)
    records = [np.concatenate([*model.encode(a, loads), first.unknowns if k == 0 else np.zeros(n_z),
                               np.zeros(n_z * n_z)]) for k, a in enumerate(path)]
    n_out = sum(warm_step.nnz_out(k) for k in range(warm_step.n_out()))
    offsets = np.cumsum([0] + [warm_step.nnz_out(k) for k in range(warm_step.n_out())])
    stats, outputs = run_raw(harness, generated.library, generated.function_names["warm_step"], records, "carry", 1, n_out, "cpu")
    index, tips = reference
    errors = np.linalg.norm(outputs[index, n_z : n_z + 3] - tips, axis=1)
    lengths = np.array([model.robot.tubes[0].length - path[k].beta[0] for k in index])
    stages = outputs[1:, offsets[warm_step.name_out().index("stage")]].astype(int)
    return {
        "model": label, "family": family, "group": group, "unknowns": n_z,
        "converged": f"{stats['converged']}/{stats['records']}",
        "stages 0/1/2": "/".join(str(int((stages == s).sum())) for s in range(3)),
        "max tip error [um]": float(errors.max() * 1e6), "J_e mean [%]": float(100 * np.mean(errors / lengths)),
        "J_e max [%]": float(100 * np.max(errors / lengths)), "C size [KB]": generated.c_size_bytes / 1024,
        "_timing": (generated, records, n_out), "warm step rounds": [], "one residual rounds": [],
        "_root": np.concatenate([first.unknowns, *model.encode(path[0], loads)]),
    }


def residual_library(model, build_dir: Path) -> SimpleNamespace:
    """The model's residual alone as a compiled library (no derivatives: seconds to build), through
    the build cache (``codegen.compile_functions``); what ``run_raw`` needs of it."""
    f = model.residual_function
    tag = hashlib.sha256(f.serialize().encode()).hexdigest()[:16]
    compiled = compile_functions(f"residual_{tag}", {"residual": f},
                                 FunctionBuildSettings(backend="c", optimization="-O2", build_dir=str(build_dir)))
    return SimpleNamespace(library=compiled.build.library, function_names={"residual": f"residual_{tag}_residual"},
                           n_out=f.nnz_out(0))


def time_rounds(entries: list[dict], harness: Path, rounds: int, repeats: int) -> None:
    """Round-robin timing of every library; each entry keeps the smallest per-round median."""
    for r in range(rounds):
        for entry in entries:
            generated, records, n_out = entry["_timing"]
            stats, _ = run_raw(harness, generated.library, generated.function_names["warm_step"], records, "carry", repeats, n_out, "cpu")
            entry["warm step rounds"].append(stats["median_us"])
            stats, _ = run_raw(harness, generated.library, generated.function_names["warm_step"], records[:1] * 50, "cold", repeats, n_out, "cpu")
            entry["one residual rounds"].append(stats["median_us"])
            if "_residual" in entry:
                library, record = entry["_residual"]
                stats, _ = run_raw(harness, library.library, library.function_names["residual"], [record] * 200, "fixed", repeats, library.n_out,
                                        "cpu")
                entry.setdefault("residual alone rounds", []).append(stats["median_us"])
        print(f"timing round {r + 1}/{rounds} done", flush=True)
    for entry in entries:
        entry["warm step [us]"] = min(entry["warm step rounds"])
        entry["one residual [us]"] = min(entry["one residual rounds"])
        if "residual alone rounds" in entry:
            entry["residual alone [us]"] = min(entry["residual alone rounds"])


def operation_counts(function: ca.Function) -> dict:
    """Instructions of an SX Function by class (CasADi counts inputs, constants, outputs too)."""
    names = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}
    counts: dict = {}
    for k in range(function.n_instructions()):
        key = names.get(function.instruction_id(k), "other")
        counts[key] = counts.get(key, 0) + 1
    arithmetic = sum(counts.get(k, 0) for k in ("mul", "add", "sub", "twice", "sq", "neg"))
    return {"n_instructions": function.n_instructions(), "sin+cos": counts.get("sin", 0) + counts.get("cos", 0),
            "sqrt": counts.get("sqrt", 0), "div": counts.get("div", 0), "if_else": counts.get("if_else_zero", 0),
            "mul/add/sub": arithmetic}


def piece_operations(robot) -> list[dict]:
    """Operations of one PCS piece per order, one RK4 step, and their rates at zero length."""
    functions = {f"PCS order {order} piece": PCSModel(robot, pieces_per_section=1, order=order,
                                                      point_force_slots=0)._piece_function(False)
                 for order in (1, 2, 4)}
    functions["Cosserat RK4 step"] = CosseratModel(robot, steps_per_segment=1, point_force_slots=0)._rk4_step_function()
    for name in ("PCS order 4 piece", "Cosserat RK4 step"):
        functions[f"its rate at zero length ({name})"] = rate_at_zero_length(functions[name])
    return [{"function": name, **operation_counts(f)} for name, f in functions.items()]


def equal_cost_rows(entries: list[dict]) -> list[dict]:
    """For each PCS model of the curve: RK4's error at the same warm-step cost and RK4's cost for
    the same error (log-log interpolation between the RK4 points; None outside them)."""
    rk4 = sorted((e["warm step [us]"], e["max tip error [um]"]) for e in entries
                 if e["family"] == "Cosserat" and e["group"] == "curve")
    cost, error = np.log([c for c, _ in rk4]), np.log([e for _, e in rk4])
    by_error = np.argsort(error)
    rows = []
    for e in entries:
        if e["family"] != "PCS" or e["group"] != "curve":
            continue
        c, err = np.log(e["warm step [us]"]), np.log(e["max tip error [um]"])
        at_cost = float(np.exp(np.interp(c, cost, error))) if cost[0] <= c <= cost[-1] else None
        for_error = (float(np.exp(np.interp(err, error[by_error], cost[by_error])))
                     if error.min() <= err <= error.max() else None)
        rows.append({"model": e["model"], "warm step [us]": e["warm step [us]"],
                     "max tip error [um]": e["max tip error [um]"], "RK4 error at this cost [um]": at_cost,
                     "RK4 cost for this error [us]": for_error})
    return rows


def slot_rows(entries: list[dict]) -> list[dict]:
    """0 slots, 2 slots skipped, 2 slots evaluated: warm step and one residual, as ratios to 0 slots."""
    by_label = {e["model"]: e for e in entries}
    rows = []
    for e in entries:
        if e["group"] != "slots" or not e["model"].endswith(", 2 slots"):
            continue
        base = e["model"][: -len(", 2 slots")]
        zero, evaluated = by_label.get(base), by_label[base + ", 2 slots, empty segments evaluated"]
        if zero is None:
            continue
        row = {"model": base}
        for key in ("warm step [us]", "one residual [us]", "residual alone [us]"):
            row[key + ", 0 slots"] = zero[key]
            row[key + ", 2 slots before"] = evaluated[key]
            row[key + ", 2 slots after"] = e[key]
            row[key + " ratio 2/0 before"] = evaluated[key] / zero[key]
            row[key + " ratio 2/0 after"] = e[key] / zero[key]
        rows.append(row)
    return rows


def _cell(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)


def _table(rows: list[dict], keys: list[str]) -> list[str]:
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    return lines + ["| " + " | ".join(_cell(r.get(k)) for k in keys) + " |" for r in rows]


def markdown(entries, equal_cost, slots, operations, rounds) -> str:
    """The four tables."""
    curve_keys = ["model", "warm step [us]", "one residual [us]", "max tip error [um]", "J_e mean [%]", "J_e max [%]",
                  "converged", "stages 0/1/2", "C size [KB]"]
    slot_keys = ["model"] + [f"{k}{s}" for k in ("warm step [us]", "residual alone [us]")
                             for s in (", 0 slots", ", 2 slots before", ", 2 slots after", " ratio 2/0 before",
                                       " ratio 2/0 after")]
    head = (f"`python -m ctr_casadi.bench.error_cost` on {platform.machine()}, casadi {ca.__version__}, "
            f"{time.strftime('%Y-%m-%d')}; thread CPU time, smallest of {rounds} round-robin rounds.")
    return "\n".join([
        "# Error and cost in generated C", "", head, "",
        "## Error against warm-step cost (0 point-force slots)", "",
        *_table([e for e in entries if e["group"] == "curve"], curve_keys),
        "", "## At equal cost and at equal error, against Cosserat-RK4", "",
        *_table(equal_cost, list(equal_cost[0]) if equal_cost else ["model"]),
        "", "## Unused point-force slots (before: empty segments evaluated; after: skipped)", "",
        *_table(slots, slot_keys), "", "## Operations of one piece (SX instructions)", "",
        *_table(operations, list(operations[0])), "",
    ])


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m ctr_casadi.bench.error_cost", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few models, a 40-step path, one round (a smoke run)")
    parser.add_argument("--rounds", type=int, default=3, help="round-robin timing rounds (default 3)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of the path per round (default 3)")
    parser.add_argument("--build-dir", type=Path, default=None, help="library cache (default: the build folder)")
    parser.add_argument("--output", type=Path, default=None, help="Markdown (default <build folder>/error_cost.md)")
    args = parser.parse_args(argv)
    rounds, steps = (1, 40) if args.quick else (args.rounds, 200)
    build_dir = args.build_dir or default_build_dir()
    output = args.output or build_dir / ("error_cost_quick.md" if args.quick else "error_cost.md")
    robot, loads = presets.table2(), presets.table3_loads()
    path = actuation_path(steps)
    reference = path_reference(robot, loads, path, build_dir / f"error_cost_reference_{steps}.npz")
    harness = compile_harness(build_dir, CodegenSettings().resolved_compiler())
    entries, cases = [], model_cases(args.quick)
    slot_labels = {label for label, _, group, _ in cases if group == "slots"}
    for label, family, group, build in cases:
        start = time.perf_counter()
        model = build(robot)
        entries.append(prepare(label, family, group, model, path, loads, reference, harness, build_dir))
        if group == "slots" or label + ", 2 slots" in slot_labels:
            entries[-1]["_residual"] = (residual_library(model, build_dir), entries[-1]["_root"])
        print(f"{label}: ready in {time.perf_counter() - start:.0f} s, max tip error "
              f"{entries[-1]['max tip error [um]']:.3g} um, {entries[-1]['converged']}", flush=True)
    time_rounds(entries, harness, rounds, args.repeats)
    for entry in entries:
        for key in ("_timing", "_residual", "_root"):
            entry.pop(key, None)
    result = {"entries": entries, "equal_cost": equal_cost_rows(entries), "slots": slot_rows(entries),
              "operations": piece_operations(robot)}
    text = markdown(entries, result["equal_cost"], result["slots"], result["operations"], rounds)
    print(text)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(text)
    output.with_suffix(".json").write_text(json.dumps(result, indent=1))
    print(f"written to {output}")
    return result


if __name__ == "__main__":
    main()
